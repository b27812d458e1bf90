// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Colour graph cut (GrabCut, Rother, Kolmogorov and Blake 2004): a mask refined
/// from a trimap by iterated colour models and a minimum cut.
///
/// The caller marks every pixel as certain background, certain foreground, probably
/// background or probably foreground (`cut_label`). The certain pixels never change; the
/// probable ones are relabelled:
///  1. Each class (foreground: certain and probable foreground pixels; background: the
///     rest) gets a Gaussian mixture of `components` full-covariance components over 8-bit
///     RGB, first from k-means (k-means++ seeding from `std::mt19937{seed}` over at most
///     `kmeans_samples` evenly strided pixels of the class), then from its pixels' component
///     assignments.
///  2. Each iteration (`iterations` of them): every pixel is assigned the component of its
///     class's mixture under which its colour is most likely, the mixtures are refitted,
///     and the probable pixels are labelled by a minimum cut of the energy
///     `sum_p D_p(label_p) + sum_{p,q 8-neighbours, labels differ} smoothness / |p - q| *
///     exp(-beta |c_p - c_q|^2)`, where `D_p(l) = -log p_l(c_p)` (the mixture density of
///     class l) and `beta = 1 / (2 <|c_p - c_q|^2>)` over every 8-neighbour pair of the
///     image. The cut is exact (Boykov-Kolmogorov augmenting paths, `detail::max_flow`).
///
/// Only the probable pixels are nodes of the graph: a certain neighbour's pair term is
/// added to the probable pixel's link to its terminal, so the cost follows the unknown
/// band, not the image (the mixtures and `beta` still read every pixel).
///
/// Errors: `core_errc::empty_input` (an empty image, or no foreground or no background
/// pixel), `core_errc::shape_mismatch` (trimap of another size), `core_errc::invalid_argument`
/// (a trimap value above 3, naming the first pixel), `core_errc::too_large` (more than
/// `max_pixels` pixels or `max_nodes` probable ones), `perception_errc::invalid_settings`
/// (the options, naming the field). Deterministic; thread-safe (no state).
///
/// Cost: memory about 170 bytes per probable pixel plus 25 per pixel; time a few passes
/// over the image per iteration plus the cut (on a 1280 x 720 frame, about 0.3 s per
/// iteration for 330k probable pixels, see the README).
///
/// Example:
/// @code
///   gvla::image<std::uint8_t> tri(W, H, gvla::cut_label_value(gvla::cut_label::background));
///   // ... mark the object's bounding box probable background, its rough mask probable
///   // foreground, its eroded core foreground ...
///   auto mask = gvla::colour_cut(rgb, tri.view());   // 1 = foreground
/// @endcode

#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/perception/object_mask.hpp"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace gvla {

/// @brief A trimap pixel's label (the stored byte is the enumerator's value).
enum class cut_label : std::uint8_t {
  background = 0,            ///< certainly background: never changes
  foreground = 1,            ///< certainly foreground: never changes
  probably_background = 2,   ///< relabelled by the cut
  probably_foreground = 3,   ///< relabelled by the cut
};

[[nodiscard]] constexpr std::uint8_t cut_label_value(cut_label l) noexcept { return static_cast<std::uint8_t>(l); }

/// @brief `colour_cut` settings.
struct colour_cut_options {
  int iterations{3};                 ///< model refits and cuts, in [1, 64]
  int components{5};                 ///< Gaussian components per class, in [1, 16]
  double smoothness{50.0};           ///< weight of the pair term (GrabCut's gamma), in (0, 10000]
  int kmeans_samples{20000};         ///< pixels per class for the k-means start, in [16, 10^7]
  int kmeans_iterations{10};         ///< Lloyd steps of the k-means start, in [1, 100]
  std::uint32_t seed{42};            ///< k-means++ seeding's `std::mt19937` seed
  std::size_t max_pixels{std::size_t{1} << 25};  ///< larger images are `core_errc::too_large`, >= 1
  /// More probable pixels (the graph's nodes, about 170 bytes each) are `core_errc::too_large`,
  /// in [1, 2^28].
  std::size_t max_nodes{std::size_t{1} << 22};

  /// @brief Nothing, or `perception_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    const auto bad = [](const char* field, const char* rule) {
      return make_error(perception_errc::invalid_settings, std::string("colour_cut_options::") + field + " " + rule);
    };
    if (iterations < 1 || iterations > 64) return bad("iterations", "must be in [1, 64]");
    if (components < 1 || components > 16) return bad("components", "must be in [1, 16]");
    if (!(smoothness > 0.0 && smoothness <= 10000.0)) return bad("smoothness", "must be in (0, 10000]");
    if (kmeans_samples < 16 || kmeans_samples > 10000000) return bad("kmeans_samples", "must be in [16, 10^7]");
    if (kmeans_iterations < 1 || kmeans_iterations > 100) return bad("kmeans_iterations", "must be in [1, 100]");
    if (max_pixels < 1) return bad("max_pixels", "must be >= 1");
    if (max_nodes < 1 || max_nodes > (std::size_t{1} << 28)) return bad("max_nodes", "must be in [1, 2^28]");
    return {};
  }
};

namespace detail {

/// @brief Minimum s-t cut of a graph with non-negative capacities, by Boykov and
/// Kolmogorov's augmenting paths over two search trees (PAMI 2004), exact.
///
/// Nodes are `0 .. n-1`; `add_terminal(i, s, t)` adds capacity `s` from the source to i and
/// `t` from i to the sink; `add_edge(i, j, c_ij, c_ji)` an arc pair. After `solve()` (the
/// maximum flow, equal to the minimum cut's capacity) `source_side(i)` tells the cut: the
/// nodes still reachable from the source in the residual graph. Capacities are float; the
/// flow is summed in double. @pre capacities finite and >= 0 (asserted).
class max_flow {
 public:
  explicit max_flow(std::size_t nodes, std::size_t arc_pairs_hint = 0)
      : tr_(nodes, 0.0f), first_(nodes, none), parent_(nodes, none), ts_(nodes, 0), dist_(nodes, 0),
        sink_(nodes, 0), queued_(nodes, 0) {
    head_.reserve(2 * arc_pairs_hint);
    next_.reserve(2 * arc_pairs_hint);
    cap_.reserve(2 * arc_pairs_hint);
  }

  [[nodiscard]] std::size_t size() const noexcept { return tr_.size(); }

  void add_terminal(std::uint32_t i, float source_cap, float sink_cap) noexcept {
    assert(i < tr_.size() && source_cap >= 0.0f && sink_cap >= 0.0f);
    // Only the difference needs a path; the common part is cut whatever the labels.
    const float common = std::min(source_cap, sink_cap);
    flow_ += common;
    tr_[i] += source_cap - sink_cap;
  }

  void add_edge(std::uint32_t i, std::uint32_t j, float c_ij, float c_ji) {
    assert(i < tr_.size() && j < tr_.size() && i != j && c_ij >= 0.0f && c_ji >= 0.0f);
    assert(cap0_.empty() && "arcs are added before the first solve");
    const auto a = static_cast<std::uint32_t>(head_.size());
    head_.push_back(j);
    next_.push_back(first_[i]);
    cap_.push_back(c_ij);
    first_[i] = a;
    head_.push_back(i);
    next_.push_back(first_[j]);
    cap_.push_back(c_ji);
    first_[j] = a + 1;
  }

  /// @brief Forgets the flow and the terminal capacities; the arcs get back the capacities
  /// they were added with (the graph can be solved again with other terminal capacities).
  void reset() {
    if (cap0_.size() != cap_.size()) cap0_ = cap_;  // the first solve has not changed them yet
    else cap_ = cap0_;
    std::fill(tr_.begin(), tr_.end(), 0.0f);
    std::fill(parent_.begin(), parent_.end(), none);
    std::fill(ts_.begin(), ts_.end(), 0u);
    std::fill(dist_.begin(), dist_.end(), 0u);
    std::fill(sink_.begin(), sink_.end(), std::uint8_t{0});
    std::fill(queued_.begin(), queued_.end(), std::uint8_t{0});
    active_.clear();
    head_active_ = 0;
    orphans_.clear();
    time_ = 0;
    flow_ = 0.0;
  }

  /// @brief Runs the maximum flow and returns its value (call `reset` before solving again).
  double solve() {
    if (cap0_.size() != cap_.size()) cap0_ = cap_;
    const auto n = static_cast<std::uint32_t>(tr_.size());
    for (std::uint32_t i = 0; i < n; ++i) {
      if (tr_[i] != 0.0f) {
        sink_[i] = tr_[i] < 0.0f;
        parent_[i] = terminal;
        ts_[i] = 0;
        dist_[i] = 1;
        activate(i);
      }
    }
    std::uint32_t current = none;
    for (;;) {
      std::uint32_t i = current;
      if (i == none || parent_[i] == none) {
        i = next_active();
        if (i == none) break;
      }
      const std::uint32_t bridge = grow(i);
      ++time_;
      if (bridge == none) {
        current = none;
        continue;
      }
      current = i;  // the node may reach the other tree again
      augment(bridge);
      adopt();
    }
    return flow_;
  }

  /// @brief After `solve()`: whether node i is on the source side of the minimum cut.
  [[nodiscard]] bool source_side(std::uint32_t i) const noexcept { return parent_[i] != none && !sink_[i]; }

 private:
  static constexpr std::uint32_t none = std::numeric_limits<std::uint32_t>::max();
  static constexpr std::uint32_t terminal = none - 1;
  static constexpr std::uint32_t orphan = none - 2;
  static constexpr std::uint32_t far = std::numeric_limits<std::uint32_t>::max();

  void activate(std::uint32_t i) {
    if (queued_[i]) return;
    queued_[i] = 1;
    active_.push_back(i);
  }

  std::uint32_t next_active() {
    while (head_active_ < active_.size()) {
      const std::uint32_t i = active_[head_active_++];
      queued_[i] = 0;
      if (parent_[i] != none) return i;
    }
    active_.clear();
    head_active_ = 0;
    return none;
  }

  // Residual capacity from the tree's side: for the source tree the arc i -> j, for the
  // sink tree the arc j -> i (arc a ^ 1).
  [[nodiscard]] float towards(std::uint32_t a, bool sink) const noexcept { return sink ? cap_[a ^ 1u] : cap_[a]; }

  // Grows the tree of i by one layer; returns the arc from the source tree to the sink
  // tree when the trees meet (else none).
  std::uint32_t grow(std::uint32_t i) {
    const bool s = sink_[i] != 0;
    for (std::uint32_t a = first_[i]; a != none; a = next_[a]) {
      if (!(towards(a, s) > 0.0f)) continue;
      const std::uint32_t j = head_[a];
      if (parent_[j] == none) {
        sink_[j] = s;
        parent_[j] = a ^ 1u;
        ts_[j] = ts_[i];
        dist_[j] = dist_[i] + 1;
        activate(j);
      } else if ((sink_[j] != 0) != s) {
        return s ? (a ^ 1u) : a;
      } else if (ts_[j] <= ts_[i] && dist_[j] > dist_[i]) {
        parent_[j] = a ^ 1u;  // a shorter path to the root
        ts_[j] = ts_[i];
        dist_[j] = dist_[i] + 1;
      }
    }
    return none;
  }

  // Augmentation's orphans go to the front, adoption's to the back (as in the authors'
  // implementation): the orphans nearest the saturated arcs are adopted first.
  void make_orphan(std::uint32_t i, bool front) {
    parent_[i] = orphan;
    if (front) orphans_.push_front(i);
    else orphans_.push_back(i);
  }

  // `bridge` is an arc from a source-tree node to a sink-tree node with residual capacity.
  void augment(std::uint32_t bridge) {
    float b = cap_[bridge];
    for (std::uint32_t x = head_[bridge ^ 1u];;) {  // up the source tree
      const std::uint32_t pa = parent_[x];
      if (pa == terminal) {
        b = std::min(b, tr_[x]);
        break;
      }
      b = std::min(b, cap_[pa ^ 1u]);
      x = head_[pa];
    }
    for (std::uint32_t x = head_[bridge];;) {  // down the sink tree
      const std::uint32_t pa = parent_[x];
      if (pa == terminal) {
        b = std::min(b, -tr_[x]);
        break;
      }
      b = std::min(b, cap_[pa]);
      x = head_[pa];
    }
    cap_[bridge] -= b;
    cap_[bridge ^ 1u] += b;
    for (std::uint32_t x = head_[bridge ^ 1u];;) {
      const std::uint32_t pa = parent_[x];
      if (pa == terminal) {
        tr_[x] -= b;
        if (!(tr_[x] > 0.0f)) {
          tr_[x] = 0.0f;
          make_orphan(x, true);
        }
        break;
      }
      cap_[pa] += b;
      cap_[pa ^ 1u] -= b;
      if (!(cap_[pa ^ 1u] > 0.0f)) make_orphan(x, true);
      x = head_[pa];
    }
    for (std::uint32_t x = head_[bridge];;) {
      const std::uint32_t pa = parent_[x];
      if (pa == terminal) {
        tr_[x] += b;
        if (!(tr_[x] < 0.0f)) {
          tr_[x] = 0.0f;
          make_orphan(x, true);
        }
        break;
      }
      cap_[pa ^ 1u] += b;
      cap_[pa] -= b;
      if (!(cap_[pa] > 0.0f)) make_orphan(x, true);
      x = head_[pa];
    }
    flow_ += b;
  }

  // The orphans find a new parent in their tree (one whose path reaches the terminal) or
  // leave it.
  void adopt() {
    while (!orphans_.empty()) {
      const std::uint32_t i = orphans_.front();
      orphans_.pop_front();
      const bool s = sink_[i] != 0;
      std::uint32_t best = none;
      std::uint32_t dmin = far;
      for (std::uint32_t a = first_[i]; a != none; a = next_[a]) {
        // the residual arc from j towards i (source tree) or from i towards j (sink tree)
        if (!(towards(a ^ 1u, s) > 0.0f)) continue;
        const std::uint32_t j = head_[a];
        if (parent_[j] == none || (sink_[j] != 0) != s) continue;
        std::uint32_t d = 0;
        for (std::uint32_t x = j;;) {
          if (ts_[x] == time_) {
            d += dist_[x];
            break;
          }
          const std::uint32_t pa = parent_[x];
          ++d;
          if (pa == terminal) {
            ts_[x] = time_;
            dist_[x] = 1;
            break;
          }
          if (pa == orphan) {
            d = far;
            break;
          }
          x = head_[pa];
        }
        if (d == far) continue;
        if (d < dmin) {
          best = a;
          dmin = d;
        }
        for (std::uint32_t x = j; ts_[x] != time_; x = head_[parent_[x]]) {
          ts_[x] = time_;
          dist_[x] = d--;
        }
      }
      if (best != none) {
        parent_[i] = best;
        ts_[i] = time_;
        dist_[i] = dmin + 1;
        continue;
      }
      for (std::uint32_t a = first_[i]; a != none; a = next_[a]) {
        const std::uint32_t j = head_[a];
        const std::uint32_t pj = parent_[j];
        if (pj == none || (sink_[j] != 0) != s) continue;
        if (towards(a ^ 1u, s) > 0.0f) activate(j);
        if (pj != terminal && pj != orphan && head_[pj] == i) make_orphan(j, false);
      }
      parent_[i] = none;
    }
  }

  std::vector<float> tr_;               // source minus sink residual capacity per node
  std::vector<std::uint32_t> first_;    // first arc of each node
  std::vector<std::uint32_t> parent_;   // arc to the parent, terminal, orphan or none
  std::vector<std::uint32_t> ts_;       // time the distance was last known to hold
  std::vector<std::uint32_t> dist_;     // distance to the terminal (a heuristic)
  std::vector<std::uint8_t> sink_;      // in the sink tree
  std::vector<std::uint8_t> queued_;    // in the active queue
  std::vector<std::uint32_t> head_, next_;
  std::vector<float> cap_, cap0_;  // residual and original arc capacities
  std::vector<std::uint32_t> active_;
  std::size_t head_active_{0};
  std::deque<std::uint32_t> orphans_;
  std::uint32_t time_{0};
  double flow_{0.0};
};

/// @brief A Gaussian mixture over 8-bit RGB with full covariances.
class colour_gmm {
 public:
  explicit colour_gmm(int k) : k_(k), comp_(static_cast<std::size_t>(k)), acc_(static_cast<std::size_t>(k)) {}

  [[nodiscard]] int size() const noexcept { return k_; }

  void clear_samples() noexcept {
    for (auto& a : acc_) a = {};
  }
  void add_sample(int k, const rgb8& c) noexcept {
    auto& a = acc_[static_cast<std::size_t>(k)];
    const double v[3] = {double(c.r), double(c.g), double(c.b)};
    a.n += 1.0;
    for (int i = 0; i < 3; ++i) {
      a.s[i] += v[i];
      for (int j = 0; j < 3; ++j) a.ss[3 * i + j] += v[i] * v[j];
    }
  }

  /// @brief Refits the components from the samples added since `clear_samples`.
  void fit() {
    double total = 0.0;
    for (const auto& a : acc_) total += a.n;
    for (std::size_t k = 0; k < comp_.size(); ++k) {
      const auto& a = acc_[k];
      auto& c = comp_[k];
      c.log_weight = -std::numeric_limits<double>::infinity();
      if (a.n <= 0.0 || total <= 0.0) continue;
      double m[3], cov[9];
      for (int i = 0; i < 3; ++i) m[i] = a.s[i] / a.n;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) cov[3 * i + j] = a.ss[3 * i + j] / a.n - m[i] * m[j];
      // A component over a few equal colours has a singular covariance: regularise.
      for (double eps = 0.01;; eps *= 10.0) {
        double r[9];
        std::copy(cov, cov + 9, r);
        for (int i = 0; i < 3; ++i) r[4 * i] += eps;
        const double det = r[0] * (r[4] * r[8] - r[5] * r[7]) - r[1] * (r[3] * r[8] - r[5] * r[6]) +
                           r[2] * (r[3] * r[7] - r[4] * r[6]);
        if (det > 1e-12 || eps > 1e6) {
          const double id = 1.0 / det;
          c.inv[0] = (r[4] * r[8] - r[5] * r[7]) * id;
          c.inv[1] = (r[2] * r[7] - r[1] * r[8]) * id;
          c.inv[2] = (r[1] * r[5] - r[2] * r[4]) * id;
          c.inv[3] = (r[5] * r[6] - r[3] * r[8]) * id;
          c.inv[4] = (r[0] * r[8] - r[2] * r[6]) * id;
          c.inv[5] = (r[2] * r[3] - r[0] * r[5]) * id;
          c.inv[6] = (r[3] * r[7] - r[4] * r[6]) * id;
          c.inv[7] = (r[1] * r[6] - r[0] * r[7]) * id;
          c.inv[8] = (r[0] * r[4] - r[1] * r[3]) * id;
          // log of weight / sqrt((2 pi)^3 det)
          c.log_weight = std::log(a.n / total) - 0.5 * std::log(det) - 1.5 * std::log(2.0 * 3.14159265358979323846);
          break;
        }
      }
      std::copy(m, m + 3, c.mean);
    }
  }

  /// @brief log(weight_k N(c; mean_k, cov_k)); -inf for an empty component.
  [[nodiscard]] double log_component(int k, const rgb8& col) const noexcept {
    const auto& c = comp_[static_cast<std::size_t>(k)];
    if (!(c.log_weight > -std::numeric_limits<double>::infinity())) return c.log_weight;
    const double d[3] = {col.r - c.mean[0], col.g - c.mean[1], col.b - c.mean[2]};
    const double q = d[0] * (c.inv[0] * d[0] + c.inv[1] * d[1] + c.inv[2] * d[2]) +
                     d[1] * (c.inv[3] * d[0] + c.inv[4] * d[1] + c.inv[5] * d[2]) +
                     d[2] * (c.inv[6] * d[0] + c.inv[7] * d[1] + c.inv[8] * d[2]);
    return c.log_weight - 0.5 * q;
  }

  /// @brief The component under which the colour is most likely (ties: the lowest).
  [[nodiscard]] int best_component(const rgb8& col) const noexcept {
    int best = 0;
    double lb = log_component(0, col);
    for (int k = 1; k < k_; ++k) {
      const double l = log_component(k, col);
      if (l > lb) {
        lb = l;
        best = k;
      }
    }
    return best;
  }

  /// @brief -log of the mixture density, capped at 1e4 (a colour no component explains).
  [[nodiscard]] double cost(const rgb8& col) const noexcept {
    double mx = -std::numeric_limits<double>::infinity();
    double l[16];
    for (int k = 0; k < k_; ++k) {
      l[k] = log_component(k, col);
      mx = std::max(mx, l[k]);
    }
    if (!(mx > -std::numeric_limits<double>::infinity())) return 1e4;
    double s = 0.0;
    for (int k = 0; k < k_; ++k) s += std::exp(l[k] - mx);
    return std::min(1e4, -(mx + std::log(s)));
  }

 private:
  struct component {
    double mean[3]{};
    double inv[9]{};
    double log_weight{-std::numeric_limits<double>::infinity()};
  };
  struct sums {
    double n{0.0};
    double s[3]{};
    double ss[9]{};
  };
  int k_;
  std::vector<component> comp_;
  std::vector<sums> acc_;
};

[[nodiscard]] inline double colour_dist2(const rgb8& a, const rgb8& b) noexcept {
  const double dr = double(a.r) - b.r, dg = double(a.g) - b.g, db = double(a.b) - b.b;
  return dr * dr + dg * dg + db * db;
}

/// @brief k-means (k-means++ seeding, then Lloyd steps) over strided samples of `px`;
/// writes each pixel's nearest centre to `comp`.
inline void kmeans_start(const std::vector<rgb8>& px, int k, const colour_cut_options& o, std::vector<std::uint8_t>& comp) {
  comp.assign(px.size(), 0);
  if (px.empty()) return;
  const std::size_t step = std::max<std::size_t>(1, px.size() / static_cast<std::size_t>(o.kmeans_samples));
  std::vector<rgb8> smp;
  for (std::size_t i = 0; i < px.size(); i += step) smp.push_back(px[i]);
  std::mt19937 rng(o.seed);
  std::vector<std::array<double, 3>> ctr;
  std::vector<double> d2(smp.size(), std::numeric_limits<double>::infinity());
  const auto dist_to = [](const rgb8& c, const std::array<double, 3>& m) {
    const double a = c.r - m[0], b = c.g - m[1], e = c.b - m[2];
    return a * a + b * b + e * e;
  };
  {
    const rgb8& c0 = smp[rng() % smp.size()];  // mt19937's output is the same everywhere; the distributions' are not
    ctr.push_back({double(c0.r), double(c0.g), double(c0.b)});
  }
  while (static_cast<int>(ctr.size()) < k) {
    double total = 0.0;
    for (std::size_t i = 0; i < smp.size(); ++i) {
      d2[i] = std::min(d2[i], dist_to(smp[i], ctr.back()));
      total += d2[i];
    }
    if (!(total > 0.0)) break;  // fewer distinct colours than components
    double r = static_cast<double>(rng()) / 4294967296.0 * total;
    std::size_t pick = smp.size() - 1;
    for (std::size_t i = 0; i < smp.size(); ++i) {
      r -= d2[i];
      if (r <= 0.0 && d2[i] > 0.0) {
        pick = i;
        break;
      }
    }
    ctr.push_back({double(smp[pick].r), double(smp[pick].g), double(smp[pick].b)});
  }
  const auto nearest = [&](const rgb8& c) {
    std::size_t b = 0;
    double bd = dist_to(c, ctr[0]);
    for (std::size_t j = 1; j < ctr.size(); ++j) {
      const double d = dist_to(c, ctr[j]);
      if (d < bd) {
        bd = d;
        b = j;
      }
    }
    return b;
  };
  std::vector<std::array<double, 4>> acc(ctr.size());
  for (int it = 0; it < o.kmeans_iterations; ++it) {
    for (auto& a : acc) a = {0.0, 0.0, 0.0, 0.0};
    for (const rgb8& c : smp) {
      auto& a = acc[nearest(c)];
      a[0] += c.r;
      a[1] += c.g;
      a[2] += c.b;
      a[3] += 1.0;
    }
    for (std::size_t j = 0; j < ctr.size(); ++j)
      if (acc[j][3] > 0.0) ctr[j] = {acc[j][0] / acc[j][3], acc[j][1] / acc[j][3], acc[j][2] / acc[j][3]};
  }
  for (std::size_t i = 0; i < px.size(); ++i) comp[i] = static_cast<std::uint8_t>(nearest(px[i]));
}

}  // namespace detail

/// @brief The foreground of a trimap after the colour graph cut (see the file doc).
/// @param[in] rgb the colour image.
/// @param[in] trimap `cut_label` values, the size of `rgb`.
/// @return a mask of `rgb`'s size, 1 where the pixel is foreground (certain, or probable
///         after the cut), else 0; or an error (see the file doc).
[[nodiscard]] inline result<image<std::uint8_t>> colour_cut(image_view<rgb8> rgb, image_view<std::uint8_t> trimap,
                                                            const colour_cut_options& o = {}) {
  if (auto ok = o.validate(); !ok) return forward_error(ok.error());
  if (rgb.empty()) return make_error(core_errc::empty_input, "the colour image is empty");
  if (auto ok = check_same_shape(trimap, rgb, "trimap and colour"); !ok) return forward_error(ok.error());
  const int W = rgb.width(), H = rgb.height();
  const std::size_t n = rgb.size();
  if (n > o.max_pixels)
    return make_error(core_errc::too_large,
                      "the image has " + std::to_string(n) + " pixels, more than colour_cut_options::max_pixels");
  std::vector<rgb8> px(n);
  std::vector<std::uint8_t> lab(n);
  std::size_t n_fg = 0, n_bg = 0, n_unknown = 0;
  for (int y = 0; y < H; ++y) {
    const rgb8* cr = rgb.row(y);
    const std::uint8_t* tr = trimap.row(y);
    for (int x = 0; x < W; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(W) + static_cast<std::size_t>(x);
      if (tr[x] > 3)
        return make_error(core_errc::invalid_argument, "trimap value " + std::to_string(tr[x]) + " at pixel (" +
                                                           std::to_string(x) + ", " + std::to_string(y) +
                                                           ") is not a cut_label (0..3)");
      px[i] = cr[x];
      lab[i] = tr[x];
      const bool fg = tr[x] == 1 || tr[x] == 3;
      n_fg += fg;
      n_bg += !fg;
      n_unknown += tr[x] >= 2;
    }
  }
  if (n_unknown > o.max_nodes)
    return make_error(core_errc::too_large, "the trimap has " + std::to_string(n_unknown) +
                                                " probable pixels, more than colour_cut_options::max_nodes");
  if (n_fg == 0) return make_error(core_errc::empty_input, "the trimap has no foreground pixel");
  if (n_bg == 0) return make_error(core_errc::empty_input, "the trimap has no background pixel");
  image<std::uint8_t> out(W, H, 0);
  const auto is_fg = [&](std::size_t i) { return lab[i] == 1 || lab[i] == 3; };
  if (n_unknown == 0) {
    for (std::size_t i = 0; i < n; ++i) out.storage()[i] = is_fg(i) ? 1 : 0;
    return out;
  }

  // beta from every 8-neighbour pair (four directions each).
  constexpr int dx[4] = {1, -1, 0, 1};
  constexpr int dy[4] = {0, 1, 1, 1};
  double sum = 0.0;
  std::size_t pairs = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      for (int d = 0; d < 4; ++d) {
        const int u = x + dx[d], v = y + dy[d];
        if (u < 0 || u >= W || v >= H) continue;
        sum += detail::colour_dist2(px[static_cast<std::size_t>(y) * W + x], px[static_cast<std::size_t>(v) * W + u]);
        ++pairs;
      }
  const double beta = (pairs == 0 || sum <= 0.0) ? 0.0 : 1.0 / (2.0 * sum / static_cast<double>(pairs));

  // The probable pixels are the graph's nodes.
  std::vector<std::uint32_t> node(n, std::numeric_limits<std::uint32_t>::max());
  std::vector<std::uint32_t> where;
  where.reserve(n_unknown);
  for (std::size_t i = 0; i < n; ++i)
    if (lab[i] >= 2) {
      node[i] = static_cast<std::uint32_t>(where.size());
      where.push_back(static_cast<std::uint32_t>(i));
    }

  // Start: k-means per class.
  const int K = o.components;
  detail::colour_gmm fg(K), bg(K);
  std::vector<std::uint8_t> comp(n, 0);
  {
    std::vector<rgb8> cf, cb;
    std::vector<std::size_t> idf, idb;
    cf.reserve(n_fg);
    cb.reserve(n_bg);
    for (std::size_t i = 0; i < n; ++i) {
      if (is_fg(i)) {
        cf.push_back(px[i]);
        idf.push_back(i);
      } else {
        cb.push_back(px[i]);
        idb.push_back(i);
      }
    }
    std::vector<std::uint8_t> kf, kb;
    detail::kmeans_start(cf, K, o, kf);
    detail::kmeans_start(cb, K, o, kb);
    for (std::size_t j = 0; j < idf.size(); ++j) comp[idf[j]] = kf[j];
    for (std::size_t j = 0; j < idb.size(); ++j) comp[idb[j]] = kb[j];
  }
  const auto refit = [&] {
    fg.clear_samples();
    bg.clear_samples();
    for (std::size_t i = 0; i < n; ++i) (is_fg(i) ? fg : bg).add_sample(comp[i], px[i]);
    fg.fit();
    bg.fit();
  };
  refit();

  // The graph: the pair terms do not change between iterations, only the terminal links.
  const double diag = 1.0 / std::sqrt(2.0);
  detail::max_flow g(where.size(), 4 * where.size());
  std::vector<float> to_fg(where.size(), 0.0f), to_bg(where.size(), 0.0f);  // pair terms to certain pixels
  for (std::size_t k = 0; k < where.size(); ++k) {
    const std::size_t i = where[k];
    const int x = static_cast<int>(i % static_cast<std::size_t>(W)), y = static_cast<int>(i / static_cast<std::size_t>(W));
    // Each pair once: its four forward directions, and the backward ones towards certain pixels.
    for (int d = 0; d < 8; ++d) {
      const int sx = d < 4 ? dx[d] : -dx[d - 4], sy = d < 4 ? dy[d] : -dy[d - 4];
      const int u = x + sx, v = y + sy;
      if (u < 0 || u >= W || v < 0 || v >= H) continue;
      const std::size_t j = static_cast<std::size_t>(v) * static_cast<std::size_t>(W) + static_cast<std::size_t>(u);
      const bool other_probable = lab[j] >= 2;
      if (other_probable && d >= 4) continue;  // added from the other end
      const auto w = static_cast<float>(o.smoothness * ((sx != 0 && sy != 0) ? diag : 1.0) *
                                        std::exp(-beta * detail::colour_dist2(px[i], px[j])));
      if (other_probable) g.add_edge(static_cast<std::uint32_t>(k), node[j], w, w);
      else if (lab[j] == 1) to_fg[k] += w;  // paid when k is background
      else to_bg[k] += w;
    }
  }
  for (int it = 0; it < o.iterations; ++it) {
    for (std::size_t i = 0; i < n; ++i)
      comp[i] = static_cast<std::uint8_t>(is_fg(i) ? fg.best_component(px[i]) : bg.best_component(px[i]));
    refit();
    if (it > 0) g.reset();
    for (std::size_t k = 0; k < where.size(); ++k) {
      const std::size_t i = where[k];
      // Source side is foreground: its link is cut (paid) when the pixel is background.
      // Only the difference of the two costs matters (a density above 1 gives a negative cost).
      const double cb = bg.cost(px[i]), cf = fg.cost(px[i]), lo = std::min(cb, cf);
      g.add_terminal(static_cast<std::uint32_t>(k), static_cast<float>(cb - lo) + to_fg[k],
                     static_cast<float>(cf - lo) + to_bg[k]);
    }
    g.solve();
    for (std::size_t k = 0; k < where.size(); ++k)
      lab[where[k]] = g.source_side(static_cast<std::uint32_t>(k)) ? 3 : 2;
  }
  for (std::size_t i = 0; i < n; ++i) out.storage()[i] = is_fg(i) ? 1 : 0;
  return out;
}

}  // namespace gvla
