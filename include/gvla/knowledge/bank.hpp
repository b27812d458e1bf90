// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `knowledge_bank`: the reference `knowledge_retriever` — exact top-k cosine over
/// L2-normalised embeddings, consolidation by addition, optional JSONL persistence.

#include "gvla/knowledge/concepts.hpp"
#include "gvla/knowledge/embedder.hpp"
#include "gvla/knowledge/jsonl.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <mutex>
#include <optional>
#include <shared_mutex>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

namespace gvla {

/// @brief What text of an item is embedded (and so what a query is compared with).
enum class embed_field : unsigned char {
  source_task,  ///< the past task's instruction (ReasoningBank: query-to-query similarity)
  item_text,    ///< title + description + content of the item
};

/// @brief The optional near-duplicate rule applied at `add`.
enum class dedup_rule : unsigned char {
  off,    ///< consolidation by pure addition (the paper); the default
  skip,   ///< an item whose cosine to an existing one is >= threshold is not added
  merge,  ///< ... is merged into it: tags united, new content appended, revision + 1
};

/// @brief Settings of `knowledge_bank`.
struct bank_settings {
  embed_field embed{embed_field::source_task};  ///< `source_task` or `item_text`
  dedup_rule dedup{dedup_rule::off};            ///< `off`, `skip` or `merge`
  float dedup_threshold{0.95f};  ///< cosine in [-1, 1] at or above which items are near-duplicates
  item_limits limits{};          ///< see `item_limits::validate`

  /// @brief Nothing, or `knowledge_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = knowledge_errc::invalid_settings;
    if (embed != embed_field::source_task && embed != embed_field::item_text)
      return setting_error(code, "bank_settings::embed", "must be source_task or item_text", embed);
    if (dedup != dedup_rule::off && dedup != dedup_rule::skip && dedup != dedup_rule::merge)
      return setting_error(code, "bank_settings::dedup", "must be off, skip or merge", dedup);
    if (!(dedup_threshold >= -1.0f && dedup_threshold <= 1.0f))
      return setting_error(code, "bank_settings::dedup_threshold", "must be in [-1, 1]", dedup_threshold);
    return limits.validate("bank_settings::limits");
  }
};

/// @brief Counts for `stats()`.
struct bank_stats {
  std::size_t items{0};
  std::size_t successes{0};
  std::size_t failures{0};
  std::size_t dimension{0};
  bool persistent{false};
  friend bool operator==(const bank_stats&, const bank_stats&) = default;
};

namespace detail {

#if defined(__GNUC__) || defined(__clang__)
#define GVLA_DETAIL_HAS_VECTOR_EXT 1
#endif

/// @brief Dot product in a fixed summation order (16 lanes, then a fixed tree, then the
/// tail), so the same row and query give the same bits wherever the row sits.
[[nodiscard]] inline float dot_fixed(const float* a, const float* b, std::size_t n) noexcept {
  std::size_t i = 0;
  float s = 0.0f;
#ifdef GVLA_DETAIL_HAS_VECTOR_EXT
  typedef float v4f __attribute__((vector_size(16)));
  v4f acc0{}, acc1{}, acc2{}, acc3{};
  for (; i + 16 <= n; i += 16) {
    v4f a0, a1, a2, a3, b0, b1, b2, b3;
    std::memcpy(&a0, a + i, 16);
    std::memcpy(&a1, a + i + 4, 16);
    std::memcpy(&a2, a + i + 8, 16);
    std::memcpy(&a3, a + i + 12, 16);
    std::memcpy(&b0, b + i, 16);
    std::memcpy(&b1, b + i + 4, 16);
    std::memcpy(&b2, b + i + 8, 16);
    std::memcpy(&b3, b + i + 12, 16);
    acc0 += a0 * b0;
    acc1 += a1 * b1;
    acc2 += a2 * b2;
    acc3 += a3 * b3;
  }
  const v4f t = (acc0 + acc1) + (acc2 + acc3);
  s = (t[0] + t[1]) + (t[2] + t[3]);
#else
  float acc[16] = {};
  for (; i + 16 <= n; i += 16)
    for (std::size_t j = 0; j < 16; ++j) acc[j] += a[i + j] * b[i + j];
  float t[4];
  for (std::size_t j = 0; j < 4; ++j) t[j] = (acc[j] + acc[4 + j]) + (acc[8 + j] + acc[12 + j]);
  s = (t[0] + t[1]) + (t[2] + t[3]);
#endif
  for (; i < n; ++i) s += a[i] * b[i];
  return s;
}

/// @brief Keeps the k best (score desc, index asc) of a stream of (score, index).
class top_k {
 public:
  explicit top_k(std::size_t k) : k_(k) { best_.reserve(k); }
  void push(float score, std::size_t index) {
    if (k_ == 0) return;
    if (best_.size() == k_) {
      // Indices arrive ascending, so an equal score never displaces an earlier index.
      if (!(score > best_.back().first)) return;
      best_.pop_back();
    }
    auto pos = std::upper_bound(best_.begin(), best_.end(), score,
                                [](float s, const std::pair<float, std::size_t>& e) { return s > e.first; });
    best_.insert(pos, {score, index});
  }
  [[nodiscard]] const std::vector<std::pair<float, std::size_t>>& sorted() const noexcept { return best_; }

 private:
  std::size_t k_;
  std::vector<std::pair<float, std::size_t>> best_;
};

}  // namespace detail

/// @brief The reference knowledge bank: exact top-k cosine retrieval over L2-normalised
/// embeddings, consolidation by addition, optional near-duplicate rule, and optional
/// crash-safe JSONL persistence.
///
/// @tparam E the `embedder` (default: the weight-free `hashing_embedder`).
///
/// Retrieval ranks by cosine similarity, descending; equal scores keep insertion order
/// (the older item first). Returned items are copies without their embedding.
/// What is embedded is `bank_settings::embed` (the past task, as in ReasoningBank, by
/// default). An item with an embedding of the wrong length is `dimension_mismatch`.
///
/// Thread-safety: every member may be called from several threads at once. `retrieve`
/// takes a shared lock and never waits for a disk write: adds are serialised among
/// themselves, persisted first, then published under a short exclusive lock.
/// Other processes' appends to the same file are not seen until the bank is reopened.
///
/// Example:
/// ```
/// gvla::knowledge_bank<> bank;
/// if (auto r = bank.open_file("bank.jsonl"); !r) return r.error();
/// (void)bank.add({.title = "Approach from above", .content = "...", .source_task = "pick the cube"});
/// auto hits = bank.retrieve("pick up the red cube", 5).value();
/// std::string block = gvla::render_knowledge(hits);   // for the planner's system prompt
/// ```
template <embedder E = hashing_embedder>
class knowledge_bank {
 public:
  using embedder_type = E;

  knowledge_bank() : knowledge_bank(bank_settings{}, E{}) {}
  /// Bad settings (or an embedder of dimension 0) do not throw: `open_file`, `add`,
  /// `add_batch`, `retrieve` and `retrieve_by_vector` return `knowledge_errc::invalid_settings`.
  explicit knowledge_bank(bank_settings s, E e = E{}) : settings_(s), embedder_(std::move(e)), dim_(embedder_.dimension()) {}
  knowledge_bank(const knowledge_bank&) = delete;
  knowledge_bank& operator=(const knowledge_bank&) = delete;

  [[nodiscard]] const bank_settings& settings() const noexcept { return settings_; }
  /// @brief The embedder (fixed for the bank's lifetime: stored vectors depend on it).
  [[nodiscard]] const E& embedder_model() const noexcept { return embedder_; }
  [[nodiscard]] std::size_t dimension() const noexcept { return dim_; }

  /// @brief Loads `path` (created when missing) and appends every later add to it.
  /// @pre the bank is empty and has no file yet (else `std::invalid_argument`)
  /// @return the load report (torn tail, skipped lines); or the load's error (strict
  /// mode, newer version, i/o); `dimension_mismatch` (line number in `index`) when a
  /// stored embedding has another length than `dimension()`.
  [[nodiscard]] result<load_report> open_file(const std::string& path, const jsonl_options& opt = {}) {
    if (auto ok = check_settings(); !ok) return forward_error(ok.error());
    if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
    std::scoped_lock add_lock(add_mutex_);
    {
      std::shared_lock lock(data_mutex_);
      if (!items_.empty() || file_) throw std::invalid_argument("knowledge_bank::open_file: bank already has items or a file");
    }
    auto f = jsonl_file::open(path, opt);  // creates the file and repairs a torn tail
    if (!f) return forward_error(std::move(f.error()));
    auto rep = load_jsonl(path, opt);
    if (!rep) return rep;
    if (f->repaired_bytes() > 0) {  // the open repaired what a crashed writer left: say so
      rep->torn_tail = true;
      rep->issues.insert(rep->issues.begin(),
                         error{make_error_code(knowledge_errc::torn_line),
                               "an interrupted write was repaired: " + std::to_string(f->repaired_bytes()) +
                                   " bytes (a torn line or an unfinished batch) dropped",
                               std::nullopt, std::nullopt});
    }
    if (auto ok = adopt(*rep); !ok) return forward_error(std::move(ok.error()));
    std::unique_lock lock(data_mutex_);
    file_ = std::make_unique<jsonl_file>(std::move(*f));
    store_embeddings_ = opt.store_embeddings;
    return rep;
  }

  /// @brief Reads the items of a JSONL file into this (empty) bank without opening it for
  /// writing: the file is not created, repaired or changed (a torn last line is skipped and
  /// reported), and later adds stay in memory. For read-only uses (search, statistics).
  /// Errors as `open_file`.
  [[nodiscard]] result<load_report> read_file(const std::string& path, const jsonl_options& opt = {}) {
    if (auto ok = check_settings(); !ok) return forward_error(ok.error());
    if (auto ok = opt.validate(); !ok) return forward_error(ok.error());
    std::scoped_lock add_lock(add_mutex_);
    {
      std::shared_lock lock(data_mutex_);
      if (!items_.empty() || file_) throw std::invalid_argument("knowledge_bank::read_file: bank already has items or a file");
    }
    auto rep = load_jsonl(path, opt);
    if (!rep) return rep;
    if (auto ok = adopt(*rep); !ok) return forward_error(std::move(ok.error()));
    return rep;
  }

  /// @brief Adds one item (consolidation by addition; see `bank_settings::dedup`).
  ///
  /// An empty `id` is set to `make_item_id(item)`; an empty `embedding` is computed.
  /// With a file, the item is on disk (fsynced, per `jsonl_options::sync`) before it
  /// becomes visible to `retrieve` and before `add` returns.
  /// @return what was done; `bad_item` / `bad_embedding` / `dimension_mismatch` /
  /// `duplicate_id` / an embedder error / `io_error` (then nothing changed).
  [[nodiscard]] result<add_report> add(knowledge_item item) {
    std::vector<knowledge_item> one;
    one.push_back(std::move(item));
    auto r = add_batch(std::move(one));
    if (!r) return forward_error(std::move(r.error()));
    return std::move(r->front());
  }

  /// @brief Adds several items with one write and one fsync. All or nothing: on an error
  /// (its `index` is the item's position) nothing is added; across a crash too (the lines
  /// of a batch carry `"batch": [k, n]`, and an unfinished batch is dropped whole on load
  /// and by the next writer). A failed fsync takes the lines back out of the file
  /// (`io_error`), so a retry does not meet its own phantom (`duplicate_id`).
  [[nodiscard]] result<std::vector<add_report>> add_batch(std::vector<knowledge_item> items) {
    struct pending {
      knowledge_item item;
      std::vector<float> v;
      std::optional<std::size_t> replaces;  // index into items_
    };
    if (auto ok = check_settings(); !ok) return forward_error(ok.error());
    // Validate and embed outside every lock.
    std::vector<pending> prepared;
    prepared.reserve(items.size());
    for (std::size_t i = 0; i < items.size(); ++i) {
      knowledge_item& it = items[i];
      auto fail = [i](error e) {
        e.index = i;
        return forward_error(std::move(e));
      };
      if (it.id.empty()) it.id = make_item_id(it);
      if (auto ok = validate_item(it, settings_.limits); !ok) return fail(std::move(ok.error()));
      auto v = embedding_of(it);
      if (!v) return fail(std::move(v.error()));
      it.embedding.clear();
      prepared.push_back(pending{std::move(it), std::move(*v), std::nullopt});
    }
    std::scoped_lock add_lock(add_mutex_);  // only adders change the data: reads below need no data lock
    std::vector<pending> out;                // what will be written and published
    std::unordered_map<std::string, std::size_t> out_by_id;
    std::vector<add_report> reports;
    reports.reserve(prepared.size());
    for (std::size_t i = 0; i < prepared.size(); ++i) {
      pending& p = prepared[i];
      if (index_.count(p.item.id) || out_by_id.count(p.item.id))
        return make_error(knowledge_errc::duplicate_id, "id " + p.item.id + " is already in the bank", std::nullopt, i);
      if (settings_.dedup != dedup_rule::off) {
        // Nearest among stored items (current state, including pending merges) and pending new items.
        float best = -2.0f;
        std::optional<std::size_t> best_stored, best_out;
        for (std::size_t j = 0; j < items_.size(); ++j) {
          const float* row = matrix_.data() + j * dim_;
          if (auto f = out_by_id.find(items_[j].id); f != out_by_id.end()) row = out[f->second].v.data();
          const float s = detail::dot_fixed(row, p.v.data(), dim_);
          if (s > best) {
            best = s;
            best_stored = j;
            best_out.reset();
          }
        }
        for (std::size_t j = 0; j < out.size(); ++j) {
          if (out[j].replaces) continue;  // already compared as a stored item
          const float s = detail::dot_fixed(out[j].v.data(), p.v.data(), dim_);
          if (s > best) {
            best = s;
            best_out = j;
            best_stored.reset();
          }
        }
        if (best >= settings_.dedup_threshold && (best_stored || best_out)) {
          std::size_t target;
          if (best_out) {
            target = *best_out;
          } else if (auto f = out_by_id.find(items_[*best_stored].id); f != out_by_id.end()) {
            target = f->second;
          } else {
            target = out.size();
            pending rep{items_[*best_stored], std::vector<float>(matrix_.begin() + static_cast<std::ptrdiff_t>(*best_stored * dim_),
                                                                 matrix_.begin() + static_cast<std::ptrdiff_t>((*best_stored + 1) * dim_)),
                        *best_stored};
            if (settings_.dedup == dedup_rule::skip) {
              reports.push_back(add_report{rep.item.id, add_action::skipped});
              continue;
            }
            out_by_id.emplace(rep.item.id, target);
            out.push_back(std::move(rep));
          }
          if (settings_.dedup == dedup_rule::skip) {
            reports.push_back(add_report{out[target].item.id, add_action::skipped});
            continue;
          }
          merge_into(out[target].item, p.item);
          reports.push_back(add_report{out[target].item.id, add_action::merged});
          continue;
        }
      }
      reports.push_back(add_report{p.item.id, add_action::added});
      out_by_id.emplace(p.item.id, out.size());
      out.push_back(std::move(p));
    }
    if (out.empty()) return reports;
    for (const auto& p : out)
      if (auto ok = validate_item(p.item, settings_.limits); !ok)  // a merge may outgrow the limits
        return make_error(knowledge_errc::bad_item, "merged item " + p.item.id + ": " + ok.error().message);
    if (file_) {
      std::string lines;
      for (const auto& p : out) {
        knowledge_item copy = p.item;
        copy.embedding = p.v;
        lines += item_to_json_line(copy, file_options_store_embeddings());
      }
      if (auto w = file_->append_bytes(lines); !w) return forward_error(std::move(w.error()));
    }
    std::unique_lock lock(data_mutex_);
    matrix_.reserve(matrix_.size() + out.size() * dim_);
    for (auto& p : out) {
      if (p.replaces) {
        std::copy(p.v.begin(), p.v.end(), matrix_.begin() + static_cast<std::ptrdiff_t>(*p.replaces * dim_));
        items_[*p.replaces] = std::move(p.item);
      } else {
        index_.emplace(p.item.id, items_.size());
        matrix_.insert(matrix_.end(), p.v.begin(), p.v.end());
        items_.push_back(std::move(p.item));
      }
    }
    return reports;
  }

  /// @brief The `k` items most similar to `query` (cosine of the embeddings), best first;
  /// equal scores in insertion order. `k == 0` or an empty bank give an empty vector.
  /// @return the items (copies, without embeddings); or the embedder's error.
  [[nodiscard]] result<std::vector<scored_item>> retrieve(std::string_view query, std::size_t k) const {
    if (auto ok = check_settings(); !ok) return forward_error(ok.error());
    if (k == 0) return std::vector<scored_item>{};
    auto q = embedder_.embed(query);
    if (!q) return forward_error(std::move(q.error()));
    if (q->size() != dim_)
      return make_error(knowledge_errc::bad_embedding,
                        "embedder returned " + std::to_string(q->size()) + " values, expected " + std::to_string(dim_));
    return retrieve_by_vector(*q, k);
  }

  /// @brief As `retrieve`, with a query embedding (normalised here; need not be).
  /// @return the items; `dimension_mismatch` when `q.size() != dimension()`;
  /// `bad_embedding` when `q` holds NaN/inf.
  [[nodiscard]] result<std::vector<scored_item>> retrieve_by_vector(std::span<const float> q, std::size_t k) const {
    if (auto ok = check_settings(); !ok) return forward_error(ok.error());
    if (q.size() != dim_)
      return make_error(knowledge_errc::dimension_mismatch,
                        "query has " + std::to_string(q.size()) + " values, the bank " + std::to_string(dim_));
    std::vector<float> qn(q.begin(), q.end());
    for (float v : qn)
      if (!(v == v) || v > 3.4e38f || v < -3.4e38f) return make_error(knowledge_errc::bad_embedding, "query embedding is not finite");
    l2_normalise(qn);
    std::vector<scored_item> out;
    if (k == 0) return out;
    std::shared_lock lock(data_mutex_);
    const auto hits = top_k_locked(qn.data(), k);
    out.reserve(hits.size());
    for (const auto& [score, idx] : hits) out.push_back(scored_item{items_[idx], score});
    return out;
  }

  /// @brief Indices and scores of the top k (for benchmarks and callers that keep their
  /// own item store). `qn` must be L2-normalised.
  /// @pre `qn.size() == dimension()` (else `std::invalid_argument`)
  [[nodiscard]] std::vector<std::pair<float, std::size_t>> top_k_indices(std::span<const float> qn, std::size_t k) const {
    if (qn.size() != dim_) throw std::invalid_argument("knowledge_bank::top_k_indices: dimension mismatch");
    std::shared_lock lock(data_mutex_);
    return top_k_locked(qn.data(), k);
  }

  [[nodiscard]] std::size_t size() const {
    std::shared_lock lock(data_mutex_);
    return items_.size();
  }

  /// @brief A copy of every item in insertion order (without embeddings).
  [[nodiscard]] std::vector<knowledge_item> items() const {
    std::shared_lock lock(data_mutex_);
    return items_;
  }

  /// @brief The item with this id, if any (a copy).
  [[nodiscard]] std::optional<knowledge_item> find(std::string_view id) const {
    std::shared_lock lock(data_mutex_);
    auto f = index_.find(std::string(id));
    if (f == index_.end()) return std::nullopt;
    return items_[f->second];
  }

  [[nodiscard]] bank_stats stats() const {
    std::shared_lock lock(data_mutex_);
    bank_stats s;
    s.items = items_.size();
    for (const auto& it : items_) (it.source_outcome == outcome::success ? s.successes : s.failures)++;
    s.dimension = dim_;
    s.persistent = file_ != nullptr;
    return s;
  }

 private:
  // The loaded items as the bank's: embeddings (computed where absent) in the matrix, the
  // id index. Called with add_mutex_ held.
  [[nodiscard]] result<void> adopt(const load_report& loaded) {
    // The embedding matrix is items x dimension floats: refuse it before allocating past 2 GiB.
    if (dim_ != 0 && loaded.items.size() > (std::size_t{1} << 29) / dim_)
      return make_error(knowledge_errc::too_large, std::to_string(loaded.items.size()) + " items of dimension " +
                                                       std::to_string(dim_) + " need more than 2 GiB of embeddings");
    std::vector<knowledge_item> items;
    std::vector<float> matrix;
    items.reserve(loaded.items.size());
    matrix.reserve(loaded.items.size() * dim_);
    for (std::size_t i = 0; i < loaded.items.size(); ++i) {
      knowledge_item it = loaded.items[i];
      auto v = embedding_of(it);
      if (!v) {
        v.error().message = "item " + it.id + ": " + v.error().message;
        v.error().index = i;
        return forward_error(std::move(v.error()));
      }
      it.embedding.clear();
      matrix.insert(matrix.end(), v->begin(), v->end());
      items.push_back(std::move(it));
    }
    std::unique_lock lock(data_mutex_);
    items_ = std::move(items);
    matrix_ = std::move(matrix);
    index_.clear();
    for (std::size_t i = 0; i < items_.size(); ++i) index_.emplace(items_[i].id, i);
    return {};
  }

  [[nodiscard]] bool file_options_store_embeddings() const noexcept { return store_embeddings_; }

  /// The normalised embedding of an item: its own (checked), or computed.
  [[nodiscard]] result<std::vector<float>> embedding_of(const knowledge_item& it) const {
    std::vector<float> v;
    if (!it.embedding.empty()) {
      if (it.embedding.size() != dim_)
        return make_error(knowledge_errc::dimension_mismatch,
                          "embedding has " + std::to_string(it.embedding.size()) + " values, the bank " + std::to_string(dim_));
      v = it.embedding;
    } else {
      auto e = embedder_.embed(text_of(it));
      if (!e) return forward_error(std::move(e.error()));
      if (e->size() != dim_)
        return make_error(knowledge_errc::bad_embedding,
                          "embedder returned " + std::to_string(e->size()) + " values, expected " + std::to_string(dim_));
      v = std::move(*e);
    }
    for (float x : v)
      if (!(x == x) || x > 3.4e38f || x < -3.4e38f) return make_error(knowledge_errc::bad_embedding, "embedding is not finite");
    l2_normalise(v);
    return v;
  }

  [[nodiscard]] std::string text_of(const knowledge_item& it) const {
    if (settings_.embed == embed_field::source_task) return it.source_task;
    return it.title + "\n" + it.description + "\n" + it.content;
  }

  static void merge_into(knowledge_item& target, const knowledge_item& src) {
    std::unordered_set<std::string> have(target.tags.begin(), target.tags.end());
    for (const auto& t : src.tags)
      if (have.insert(t).second) target.tags.push_back(t);
    if (target.content.find(src.content) == std::string::npos) {
      target.content += "\n";
      target.content += src.content;
    }
    ++target.revision;
  }

  [[nodiscard]] std::vector<std::pair<float, std::size_t>> top_k_locked(const float* qn, std::size_t k) const {
    const std::size_t n = items_.size();
    detail::top_k best(std::min(k, n));
    const float* m = matrix_.data();
    for (std::size_t i = 0; i < n; ++i) best.push(detail::dot_fixed(m + i * dim_, qn, dim_), i);
    return best.sorted();
  }

  /// @brief `settings_.validate()`, and an embedder dimension >= 1.
  [[nodiscard]] result<void> check_settings() const {
    if (dim_ == 0)
      return setting_error(knowledge_errc::invalid_settings, "knowledge_bank: the embedder's dimension()", "must be >= 1",
                           dim_);
    return settings_.validate();
  }

  bank_settings settings_;
  E embedder_;
  std::size_t dim_;
  bool store_embeddings_{true};
  mutable std::shared_mutex data_mutex_;  // guards items_, matrix_, index_, file_ (pointer)
  std::mutex add_mutex_;                  // serialises adds and open_file
  std::vector<knowledge_item> items_;     // insertion order, embeddings cleared
  std::vector<float> matrix_;             // items_.size() x dim_, row-major, L2-normalised rows
  std::unordered_map<std::string, std::size_t> index_;
  std::unique_ptr<jsonl_file> file_;
};

static_assert(knowledge_retriever<knowledge_bank<>>, "knowledge_bank must model knowledge_retriever");

}  // namespace gvla
