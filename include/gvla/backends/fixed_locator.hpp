// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Locators without a model, for the point front end (perception/locate_stage.hpp):
/// `fixed_locator` answers the user's own clicks (labelled pixel or normalised points), and
/// `asm_text_locator` answers a fixed VLM text parsed as an ASM answer (a scripted VLM:
/// tests, demos, a recorded answer). Both model `object_locator`.
///
/// `to_location_answer` turns a parsed ASM answer into the locator answer (roles: the first
/// object is the target, the others `other`, unless `roles` says otherwise); every
/// locator that parses ASM text uses it.

#include "gvla/core/camera.hpp"
#include "gvla/core/result.hpp"
#include "gvla/perception/asm_parser.hpp"
#include "gvla/perception/mask_predictor.hpp"
#include "gvla/perception/object_mask.hpp"

#include <Eigen/Core>

#include <cmath>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief A parsed ASM answer as a locator answer, with `text` as its raw text.
/// Roles: `roles[i]` when given, else target for the first object and `other` for the rest (as `lift_answer`).
[[nodiscard]] inline location_answer to_location_answer(asm_answer a, std::string text,
                                                        std::span<const object_role> roles = {}) {
  location_answer out;
  out.objects.reserve(a.objects.size());
  for (std::size_t i = 0; i < a.objects.size(); ++i) {
    const object_role role = i < roles.size() ? roles[i] : (i == 0 ? object_role::target : object_role::other);
    out.objects.push_back(located_object{std::move(a.objects[i].label), role, std::move(a.objects[i].points_n)});
  }
  out.warnings = std::move(a.warnings);
  out.texts.push_back(std::move(text));
  return out;
}

/// @brief Answers fixed labelled points, whatever the image and instruction (the user's clicks).
///
/// Build with `from_pixels` (checked against the image size) or fill `answer` with normalised
/// points. `locate_objects` returns `perception_errc::no_points` when there is no object.
/// Example: `auto loc = gvla::fixed_locator::from_pixels({{"cup", {{320, 240}}}}, 640, 480);`
struct fixed_locator {
  location_answer answer{};

  /// @brief One labelled object of pixel clicks.
  struct pixel_object {
    std::string label;
    std::vector<Eigen::Vector2d> points_px;
    object_role role{object_role::target};
    std::vector<Eigen::Vector2d> negatives_px{};  ///< pixels that are not this object (negative clicks)
  };

  /// @brief From pixel points of a `width` x `height` image (the first object is the target
  /// unless its role says otherwise).
  /// @return `core_errc::invalid_argument` (an image side < 1), `perception_errc::no_points`
  /// (no object, or an object without points; index = object), `perception_errc::bad_feedback`
  /// (a point off the image, [-0.5, width - 0.5) x [-0.5, height - 0.5), or not finite;
  /// index = object).
  [[nodiscard]] static result<fixed_locator> from_pixels(std::vector<pixel_object> objects, int width, int height) {
    if (width < 1 || height < 1) return make_error(core_errc::invalid_argument, "image size must be >= 1 x 1");
    if (objects.empty()) return make_error(perception_errc::no_points, "no object to locate");
    fixed_locator l;
    for (std::size_t i = 0; i < objects.size(); ++i) {
      pixel_object& o = objects[i];
      if (o.points_px.empty())
        return make_error(perception_errc::no_points, "object '" + o.label + "' has no point", std::nullopt, i);
      located_object lo{std::move(o.label), o.role, {}};
      // The image's extent, pixel centres at integers: [-0.5, W - 0.5) x [-0.5, H - 0.5)
      // (`pinhole::in_image`, what the mask predictors take).
      const auto on_image = [&](const Eigen::Vector2d& p) {
        return p.allFinite() && p.x() >= -0.5 && p.y() >= -0.5 && p.x() < width - 0.5 && p.y() < height - 0.5;
      };
      for (const Eigen::Vector2d& p : o.points_px) {
        if (!on_image(p))
          return make_error(perception_errc::bad_feedback, "point of '" + lo.label + "' is off the image", std::nullopt, i);
        lo.points_n.push_back(pixel_to_normalized(p, width, height));
      }
      for (const Eigen::Vector2d& p : o.negatives_px) {
        if (!on_image(p))
          return make_error(perception_errc::bad_feedback, "negative point of '" + lo.label + "' is off the image",
                            std::nullopt, i);
        lo.negatives_n.push_back(pixel_to_normalized(p, width, height));
      }
      l.answer.objects.push_back(std::move(lo));
    }
    return l;
  }

  [[nodiscard]] result<location_answer> locate_objects(image_view<rgb8>, std::string_view) const {
    if (answer.objects.empty()) return make_error(perception_errc::no_points, "the fixed locator has no object");
    return answer;
  }
};
static_assert(object_locator<fixed_locator>, "fixed_locator must model gvla::object_locator");

/// @brief A scripted VLM: answers `text`, parsed with `parse` as an ASM answer, to every request.
/// A text that does not parse is the parser's error (`perception_errc::parse_error` & co.).
struct asm_text_locator {
  std::string text;
  asm_parse_options parse{};

  [[nodiscard]] result<location_answer> locate_objects(image_view<rgb8>, std::string_view) const {
    auto a = parse_asm_answer(text, parse);
    if (!a) return forward_error(std::move(a.error()));
    return to_location_answer(std::move(*a), text);
  }
};
static_assert(object_locator<asm_text_locator>, "asm_text_locator must model gvla::object_locator");

}  // namespace gvla
