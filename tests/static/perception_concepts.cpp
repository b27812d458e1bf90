// SPDX-License-Identifier: Apache-2.0
// Compile-only: the perception concepts accept the intended shapes and reject near misses.
#include "gvla/perception/concepts.hpp"

#include <Eigen/Core>

#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace {

using gvla::click;
using gvla::feedback;
using gvla::image_view;
using gvla::result;
using gvla::rgb8;

struct good_segmenter {
  result<std::vector<gvla::object_mask>> segment(image_view<rgb8>, std::string_view) const { return {}; }
};
struct good_interactive : good_segmenter {
  result<gvla::object_mask> resegment(image_view<rgb8>, std::string_view, std::span<const click>,
                                  image_view<std::uint8_t>) const {
    return gvla::object_mask{};
  }
};
// Takes the query as std::string: still callable with a string_view? No (no implicit conversion).
struct string_query_segmenter {
  result<std::vector<gvla::object_mask>> segment(image_view<rgb8>, const std::string&) const { return {}; }
};
// Non-const member: not callable on a const model.
struct mutable_segmenter {
  result<std::vector<gvla::object_mask>> segment(image_view<rgb8>, std::string_view) { return {}; }
};
// Returns an optional (loses the error), not a result. (A bare vector would convert.)
struct no_result_segmenter {
  std::optional<std::vector<gvla::object_mask>> segment(image_view<rgb8>, std::string_view) const { return {}; }
};
// A bare vector converts to the result: accepted.
struct vector_segmenter {
  std::vector<gvla::object_mask> segment(image_view<rgb8>, std::string_view) const { return {}; }
};
// Takes a depth image instead of RGB.
struct depth_segmenter {
  result<std::vector<gvla::object_mask>> segment(image_view<float>, std::string_view) const { return {}; }
};
// Interactive without being a segmenter.
struct only_resegment {
  result<gvla::object_mask> resegment(image_view<rgb8>, std::string_view, std::span<const click>,
                                  image_view<std::uint8_t>) const {
    return gvla::object_mask{};
  }
};
// Resegment without the previous mask.
struct resegment_no_mask : good_segmenter {
  result<gvla::object_mask> resegment(image_view<rgb8>, std::string_view, std::span<const click>) const {
    return gvla::object_mask{};
  }
};
// Returns all segments instead of one.
struct resegment_many : good_segmenter {
  result<std::vector<gvla::object_mask>> resegment(image_view<rgb8>, std::string_view, std::span<const click>,
                                               image_view<std::uint8_t>) const {
    return {};
  }
};

struct good_refiner {
  result<feedback> refine(image_view<rgb8>, std::string_view, const gvla::object_mask&, std::span<const click>) const {
    return feedback{};
  }
};
struct refiner_no_history {
  result<feedback> refine(image_view<rgb8>, std::string_view, const gvla::object_mask&) const { return feedback{}; }
};
struct refiner_bool {
  bool refine(image_view<rgb8>, std::string_view, const gvla::object_mask&, std::span<const click>) const { return true; }
};
struct refiner_by_mutable_ref {
  result<feedback> refine(image_view<rgb8>, std::string_view, gvla::object_mask&, std::span<const click>) const {
    return feedback{};
  }
};

struct good_locator {
  result<std::vector<Eigen::Vector2d>> locate(image_view<rgb8>, std::string_view) const { return {}; }
};
struct locator_float_points {
  result<std::vector<Eigen::Vector2f>> locate(image_view<rgb8>, std::string_view) const { return {}; }
};
struct locator_nonconst {
  result<std::vector<Eigen::Vector2d>> locate(image_view<rgb8>, std::string_view) { return {}; }
};

}  // namespace

static_assert(gvla::segmenter<good_segmenter>);
static_assert(gvla::segmenter<good_interactive>);
static_assert(!gvla::interactive_segmenter<good_segmenter>);
static_assert(gvla::interactive_segmenter<good_interactive>);
static_assert(!gvla::segmenter<string_query_segmenter>);
static_assert(!gvla::segmenter<mutable_segmenter>);
static_assert(!gvla::segmenter<no_result_segmenter>);
static_assert(gvla::segmenter<vector_segmenter>);
static_assert(!gvla::segmenter<depth_segmenter>);
static_assert(!gvla::segmenter<only_resegment>);
static_assert(!gvla::interactive_segmenter<only_resegment>);
static_assert(!gvla::interactive_segmenter<resegment_no_mask>);
static_assert(!gvla::interactive_segmenter<resegment_many>);
static_assert(!gvla::segmenter<int>);

static_assert(gvla::point_refiner<good_refiner>);
static_assert(gvla::point_refiner<gvla::no_refiner>);
static_assert(!gvla::point_refiner<refiner_no_history>);
static_assert(!gvla::point_refiner<refiner_bool>);
static_assert(!gvla::point_refiner<refiner_by_mutable_ref>);
static_assert(!gvla::point_refiner<good_segmenter>);

static_assert(gvla::point_locator<good_locator>);
static_assert(!gvla::point_locator<locator_float_points>);
static_assert(!gvla::point_locator<locator_nonconst>);
static_assert(!gvla::point_locator<good_refiner>);
