// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Stage `perceive` from points: the paper's affordance segmentation front end. A
/// VLM answers labelled points (`object_locator`, e.g. `openai_vision_locator` on the ASM
/// prompt), optionally re-localised on zoomed crops (`point_locator`), a mask predictor
/// turns each object's points into a mask (`mask_predictor`, e.g. SAM or the embedded
/// `region_grow_predictor`), and a `point_refiner` may correct it with clicks, which go
/// back to the mask predictor with the previous mask.
///
/// Steps (`stage_failure::step`): `"input"` (no RGB image, or depth of another size),
/// `"settings"` (`locate_options::validate`, zoom asked of a locator without `locate`),
/// `"locate"` (the locator's error, no object, a point outside [0, 1]), `"predict"` (the
/// target's mask: the predictor's error, no mask, a mask of the wrong size or empty),
/// `"refine"` (the refinement loop's settings).
///
/// Per object: its points are positive clicks, its `negatives_n` negative ones; with `others_as_negative` the other objects'
/// points are negative clicks (SAM separates touching objects this way). An object that is
/// not the target and gets no mask is dropped with a warning (`perceive_report::warnings`);
/// the target's failure fails the stage. A zoom that stops early keeps the last estimate and
/// is a warning too.
///
/// In the pipeline, pass a `point_front_end<Locator, Predictor>` as the `Segmenter`; its
/// settings are `pipeline_settings::locate` (and `refine` for the click loop).
///
/// Thread-safety: as the backends' const members.

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/rgbd_view.hpp"
#include "gvla/core/stage.hpp"
#include "gvla/perception/concepts.hpp"
#include "gvla/perception/mask_predictor.hpp"
#include "gvla/perception/object_mask.hpp"
#include "gvla/perception/perceive_stage.hpp"
#include "gvla/perception/refine.hpp"
#include "gvla/perception/zoom.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Settings of the point front end.
struct locate_options {
  bool zoom{false};              ///< re-localise every point on zoomed crops (needs a `point_locator`)
  zoom_options zoom_settings{};  ///< rounds and crop size of the zoom
  bool others_as_negative{true};  ///< the other objects' points are negative clicks of each object
  bool multimask{false};          ///< ask the predictor for several masks and keep the best scored
  std::size_t max_objects{64};    ///< objects taken from the answer, 1..4096 (the rest are dropped with a warning)

  /// @brief Nothing, or `perception_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    if (auto ok = zoom_settings.validate(); !ok) return ok;
    if (max_objects < 1 || max_objects > 4096)
      return setting_error(perception_errc::invalid_settings, "locate_options::max_objects", "must be in 1..4096",
                           max_objects);
    return {};
  }
};

/// @brief The point front end as one pipeline backend: a locator and a mask predictor.
/// Use it as the pipeline's `Segmenter`:
/// @code
///   gvla::pipeline<gvla::point_front_end<gvla::openai_vision_locator, gvla::region_grow_predictor>, my_llm> p;
///   p.segmenter.locator.settings.http.base_url = "http://127.0.0.1:8080";
/// @endcode
template <class Locator, class Predictor>
struct point_front_end {
  static_assert(object_locator<Locator> || point_locator<Locator>,
                "Locator must model gvla::object_locator (locate_objects(rgb, instruction) -> "
                "result<location_answer>) or gvla::point_locator (locate(rgb, query) -> result<std::vector<Eigen::Vector2d>>)");
  static_assert(mask_predictor<Predictor>,
                "Predictor must model gvla::mask_predictor: predict(const mask_frame&, const mask_prompt&) -> "
                "result<std::vector<scored_mask>>");
  using locator_type = Locator;
  using predictor_type = Predictor;
  Locator locator{};
  Predictor predictor{};
};

/// @brief True for `point_front_end<L, P>`.
template <class T>
inline constexpr bool is_point_front_end_v = false;
template <class L, class P>
inline constexpr bool is_point_front_end_v<point_front_end<L, P>> = true;

namespace detail {

/// @brief A mask predictor seen as an interactive segmenter for one object: the refinement
/// loop's clicks are added to the object's own clicks.
template <class P>
struct predictor_segmenter {
  const P* predictor;
  const mask_frame* frame;
  std::vector<click> base;
  std::string label;
  object_role role{object_role::target};
  bool multimask{false};

  [[nodiscard]] result<gvla::object_mask> predict_one(std::span<const click> clicks,
                                                      image_view<std::uint8_t> previous) const {
    mask_prompt q;
    q.clicks = clicks;
    q.previous = previous;
    q.multimask = multimask;
    result<std::vector<scored_mask>> masks = predictor->predict(*frame, q);
    if (!masks) return forward_error(std::move(masks.error()));
    if (masks->empty()) return make_error(perception_errc::no_segments, "the mask predictor returned no mask for '" + label + "'");
    std::size_t best = 0;
    if (multimask)
      for (std::size_t i = 1; i < masks->size(); ++i)
        if ((*masks)[i].score > (*masks)[best].score) best = i;
    gvla::object_mask m{label, role, (*masks)[best].score, std::move((*masks)[best].mask)};
    if (auto ok = check_segment(m, frame->rgb); !ok) return forward_error(ok.error());
    return m;
  }

  [[nodiscard]] result<std::vector<gvla::object_mask>> segment(image_view<rgb8>, std::string_view) const {
    auto m = predict_one(base, {});
    if (!m) return forward_error(std::move(m.error()));
    std::vector<gvla::object_mask> out;
    out.push_back(std::move(*m));
    return out;
  }

  [[nodiscard]] result<gvla::object_mask> resegment(image_view<rgb8>, std::string_view, std::span<const click> clicks,
                                                    image_view<std::uint8_t> previous) const {
    std::vector<click> all = base;
    all.insert(all.end(), clicks.begin(), clicks.end());
    return predict_one(all, previous);
  }
};

/// @brief The frame's depth as float metres of `rgb`'s size (a view when it already is).
template <class DepthT>
[[nodiscard]] image_view<float> depth_metres(const depth_view<DepthT>& d, image<float>& storage) {
  if constexpr (std::is_same_v<DepthT, float>) {
    if (d.depth_scale() == 1.0f) return d.pixels();
  }
  storage = image<float>(d.width(), d.height());
  for (int y = 0; y < d.height(); ++y)
    for (int x = 0; x < d.width(); ++x) {
      const float m = d.metres(x, y);
      storage(x, y) = m == m ? m : 0.0f;  // NaN (no reading) -> 0
    }
  return storage.view();
}

}  // namespace detail

/// @brief Locates the instruction's objects, predicts a mask per object, refines with clicks
/// (see the file doc).
/// @param loc an `object_locator` (or a `point_locator`: then one object, the target,
///   labelled "target", from `loc.locate(rgb, instruction)`)
/// @param pred a `mask_predictor`
/// @param refiner a `point_refiner`, or `no_refiner{}`
/// @param frame the RGB-D frame (its depth and camera reach the predictor as `mask_frame`)
/// Example: `auto p = gvla::locate_stage(vlm, sam, gvla::no_refiner{}, frame, "pick up the cup");`
template <class L, class P, class R, class DepthT>
[[nodiscard]] stage_result<perceive_report> locate_stage(const L& loc, const P& pred, const R& refiner,
                                                         const rgbd_view<DepthT>& frame, std::string_view instruction,
                                                         const locate_options& opt = {},
                                                         const refine_options& refine_opt = {}) {
  static_assert(object_locator<L> || point_locator<L>,
                "gvla::locate_stage: the locator must model gvla::object_locator or gvla::point_locator");
  static_assert(mask_predictor<P>, "gvla::locate_stage: the predictor must model gvla::mask_predictor");
  static_assert(point_refiner<R>, "gvla::locate_stage: the refiner must model gvla::point_refiner (or be gvla::no_refiner)");
  stage_result<perceive_report> out;
  perceive_report& rep = out.report;
  const image_view<rgb8> rgb = frame.rgb;
  if (rgb.empty()) return std::move(out.fail("input", make_error(core_errc::empty_input, "the locator needs the RGB image")));
  if (auto ok = opt.validate(); !ok) return std::move(out.fail("settings", std::move(ok.error())));
  if (auto ok = refine_opt.validate(); !ok) return std::move(out.fail("settings", std::move(ok.error())));
  if constexpr (!point_locator<L>) {
    if (opt.zoom)
      return std::move(out.fail("settings", make_error(perception_errc::invalid_settings,
                                                       "locate_options::zoom needs a point_locator (locate(rgb, query))")));
  }
  mask_frame mf;
  mf.rgb = rgb;
  image<float> depth_storage;
  if (!frame.depth.pixels().empty()) {
    if (frame.depth.width() != rgb.width() || frame.depth.height() != rgb.height())
      return std::move(out.fail("input", make_error(core_errc::shape_mismatch, "depth and colour differ in size")));
    mf.depth_m = detail::depth_metres(frame.depth, depth_storage);
    mf.cam = frame.cam;
  }

  // Locate.
  location_answer answer;
  if constexpr (object_locator<L>) {
    result<location_answer> a = loc.locate_objects(rgb, instruction);
    if (!a) return std::move(out.fail("locate", std::move(a.error())));
    answer = std::move(*a);
  } else {
    result<std::vector<Eigen::Vector2d>> pts = loc.locate(rgb, instruction);
    if (!pts) return std::move(out.fail("locate", std::move(pts.error())));
    answer.objects.push_back(located_object{"target", object_role::target, std::move(*pts)});
  }
  rep.answer_warnings = std::move(answer.warnings);
  rep.texts = std::move(answer.texts);
  if (answer.objects.empty())
    return std::move(out.fail("locate", make_error(perception_errc::no_points, "the locator found no object")));
  if (answer.objects.size() > opt.max_objects) {
    rep.warnings.push_back(std::to_string(answer.objects.size() - opt.max_objects) + " located objects beyond " +
                           "locate_options::max_objects dropped");
    answer.objects.resize(opt.max_objects);
  }
  for (std::size_t i = 0; i < answer.objects.size(); ++i) {
    if (answer.objects[i].points_n.empty())
      return std::move(out.fail("locate", make_error(perception_errc::no_points,
                                                     "object '" + answer.objects[i].label + "' has no point", std::nullopt, i)));
    auto ok = detail::check_normalised(answer.objects[i].points_n);
    if (ok) ok = detail::check_normalised(answer.objects[i].negatives_n);
    if (!ok)
      return std::move(out.fail("locate", make_error(perception_errc::bad_feedback,
                                                     "object '" + answer.objects[i].label + "': " + ok.error().message,
                                                     std::nullopt, i)));
  }

  // Pixels (and zoom).
  std::vector<located_points> located;
  for (const located_object& o : answer.objects) {
    located_points lp{o.label, o.role, {}, {}};
    for (const Eigen::Vector2d& p_n : o.points_n) {
      Eigen::Vector2d px = normalized_to_pixel(p_n, rgb.width(), rgb.height());
      if constexpr (point_locator<L>) {
        if (opt.zoom) {
          auto t = zoom_relocalise(loc, rgb, o.label, px, opt.zoom_settings);
          if (t) {
            if (t->stop_error) rep.warnings.push_back("zoom on '" + o.label + "' stopped early: " + t->stop_error->what());
            px = t->px;
            lp.zoom.push_back(std::move(*t));
          } else {
            // Not reached with validated options and a finite start; kept so that a zoom
            // error is never dropped silently.
            rep.warnings.push_back("zoom on '" + o.label + "' failed, the first estimate is kept: " + t.error().what());
          }
        }
      }
      px.x() = std::clamp(px.x(), 0.0, static_cast<double>(rgb.width() - 1));
      px.y() = std::clamp(px.y(), 0.0, static_cast<double>(rgb.height() - 1));
      lp.points_px.push_back(px);
    }
    located.push_back(std::move(lp));
  }

  // Target: the first object with the target role, else the first.
  std::size_t target = 0;
  for (std::size_t i = 0; i < located.size(); ++i)
    if (located[i].role == object_role::target) {
      target = i;
      break;
    }

  // Masks.
  for (std::size_t i = 0; i < located.size(); ++i) {
    detail::predictor_segmenter<P> seg{&pred, &mf, {}, located[i].label, located[i].role, opt.multimask};
    for (const auto& px : located[i].points_px) seg.base.push_back(click{px, true});
    for (const auto& n : answer.objects[i].negatives_n)
      seg.base.push_back(click{normalized_to_pixel(n, rgb.width(), rgb.height()), false});
    if (opt.others_as_negative)
      for (std::size_t j = 0; j < located.size(); ++j)
        if (j != i)
          for (const auto& px : located[j].points_px) seg.base.push_back(click{px, false});
    result<gvla::object_mask> m = seg.predict_one(seg.base, {});
    if (!m) {
      if (i == target) return std::move(out.fail("predict", std::move(m.error())));
      rep.warnings.push_back("object '" + located[i].label + "' dropped: " + m.error().what());
      continue;
    }
    if constexpr (!is_no_refiner_v<R>) {
      auto o = refine_segment(seg, refiner, rgb, located[i].label, std::move(*m), refine_opt);
      if (!o) return std::move(out.fail("refine", std::move(o.error())));
      rep.segments.push_back(o->final_segment);
      rep.refinement.push_back(std::move(*o));
    } else {
      rep.segments.push_back(std::move(*m));
    }
    rep.located.push_back(located[i]);  // a copy: later objects still read this one's points as negatives
  }
  return out;
}

/// @brief `locate_stage` with a `point_front_end`'s backends.
template <class L, class P, class R, class DepthT>
[[nodiscard]] stage_result<perceive_report> locate_stage(const point_front_end<L, P>& fe, const R& refiner,
                                                         const rgbd_view<DepthT>& frame, std::string_view instruction,
                                                         const locate_options& opt = {},
                                                         const refine_options& refine_opt = {}) {
  return locate_stage(fe.locator, fe.predictor, refiner, frame, instruction, opt, refine_opt);
}

}  // namespace gvla
