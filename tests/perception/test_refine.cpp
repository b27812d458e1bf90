// SPDX-License-Identifier: Apache-2.0
#include "gvla/perception/refine.hpp"
#include "test_util.hpp"

#include <ostream>

#include <doctest/doctest.h>

#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

constexpr int kW = 8, kH = 6;

gvla::image<std::uint8_t> rect_mask(int x0, int y0, int x1, int y1, int w = kW, int h = kH) {
  gvla::image<std::uint8_t> m(w, h, 0);
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) m(x, y) = 255;
  return m;
}

gvla::object_mask make_segment(std::string label, gvla::image<std::uint8_t> mask, double score = 0.9) {
  gvla::object_mask s;
  s.label = std::move(label);
  s.role = gvla::object_role::target;
  s.score = score;
  s.mask = std::move(mask);
  return s;
}

/// A deterministic SAM: `segment` returns the given segments; `resegment` replays its
/// answers in order and records what it was given.
struct scripted_sam {
  std::vector<gvla::object_mask> first;
  std::vector<gvla::result<gvla::object_mask>> answers;
  mutable std::size_t calls{0};
  mutable std::vector<std::vector<gvla::click>> seen_clicks;
  mutable std::vector<std::size_t> seen_prev_set;

  gvla::result<std::vector<gvla::object_mask>> segment(gvla::image_view<gvla::rgb8>, std::string_view) const {
    return first;
  }
  gvla::result<gvla::object_mask> resegment(gvla::image_view<gvla::rgb8>, std::string_view,
                                        std::span<const gvla::click> clicks,
                                        gvla::image_view<std::uint8_t> prev) const {
    seen_clicks.emplace_back(clicks.begin(), clicks.end());
    std::size_t n = 0;
    for (int y = 0; y < prev.height(); ++y)
      for (int x = 0; x < prev.width(); ++x) n += prev(x, y) != 0;
    seen_prev_set.push_back(n);
    if (calls >= answers.size())
      return gvla::make_error(gvla::perception_errc::no_segments, "out of answers");
    return answers[calls++];
  }
};

/// A deterministic critic: replays its feedback in order and records the history it saw.
struct scripted_critic {
  std::vector<gvla::result<gvla::feedback>> answers;
  mutable std::size_t calls{0};
  mutable std::vector<std::size_t> seen_history;
  mutable std::vector<std::size_t> seen_mask_set;

  gvla::result<gvla::feedback> refine(gvla::image_view<gvla::rgb8>, std::string_view, const gvla::object_mask& s,
                                      std::span<const gvla::click> history) const {
    seen_history.push_back(history.size());
    seen_mask_set.push_back(gvla::count_set(s.mask));
    if (calls >= answers.size()) return gvla::feedback{{}, true};
    return answers[calls++];
  }
};

gvla::click neg(double x, double y) { return {Eigen::Vector2d(x, y), false}; }
gvla::click pos(double x, double y) { return {Eigen::Vector2d(x, y), true}; }

gvla::feedback fb(std::vector<gvla::click> c, bool done = false) { return gvla::feedback{std::move(c), done}; }

const std::vector<gvla::rgb8> pixels(static_cast<std::size_t>(kW * kH));
const gvla::image_view<gvla::rgb8> rgb(pixels.data(), kW, kH);

}  // namespace

static_assert(gvla::interactive_segmenter<scripted_sam>);
static_assert(gvla::point_refiner<scripted_critic>);

TEST_CASE("refine: converges when the refiner has no negative click; clicks accumulate") {
  scripted_sam sam;
  sam.answers = {make_segment("cube", rect_mask(1, 1, 5, 4)), make_segment("cube", rect_mask(2, 1, 5, 4))};
  scripted_critic critic;
  critic.answers = {fb({neg(0.0, 0.0), pos(3.0, 2.0)}), fb({neg(1.0, 1.0)}), fb({pos(3.0, 3.0)})};
  auto out = gvla::refine_segment(sam, critic, rgb, "the cube", make_segment("cube", rect_mask(0, 0, 6, 5)));
  REQUIRE(out);
  CHECK(out->reason == gvla::refine_stop::converged);
  CHECK(out->iterations == 3);
  CHECK(out->resegmentations == 2);
  CHECK_FALSE(out->stop_error.has_value());
  const std::vector<gvla::click> expect_clicks = {neg(0.0, 0.0), pos(3.0, 2.0), neg(1.0, 1.0)};
  CHECK(out->clicks == expect_clicks);
  REQUIRE(sam.seen_clicks.size() == 2);
  CHECK(sam.seen_clicks[0].size() == 2);
  CHECK(sam.seen_clicks[1] == expect_clicks);
  // The previous mask passed on: the initial one (6x5 = 30), then the first answer (4x3 = 12).
  CHECK(sam.seen_prev_set == std::vector<std::size_t>{30, 12});
  CHECK(critic.seen_history == std::vector<std::size_t>{0, 2, 3});
  CHECK(critic.seen_mask_set == std::vector<std::size_t>{30, 12, 9});
  CHECK(gvla::count_set(out->final_segment.mask) == 9);
  REQUIRE(out->feedbacks.size() == 3);
  CHECK(out->feedbacks[2].negatives() == 0);
}

TEST_CASE("refine: 'done' converges at once even with negative clicks") {
  scripted_sam sam;
  scripted_critic critic;
  critic.answers = {fb({neg(1.0, 1.0)}, true)};
  auto out = gvla::refine_segment(sam, critic, rgb, "q", make_segment("cube", rect_mask(0, 0, 2, 2)));
  REQUIRE(out);
  CHECK(out->reason == gvla::refine_stop::converged);
  CHECK(out->iterations == 1);
  CHECK(out->clicks.empty());
  CHECK(sam.seen_clicks.empty());
}

TEST_CASE("refine: stops at the iteration limit") {
  scripted_sam sam;
  for (int i = 0; i < 10; ++i) sam.answers.push_back(make_segment("cube", rect_mask(0, 0, 1 + i % 3, 2)));
  scripted_critic critic;
  for (int i = 0; i < 10; ++i) critic.answers.push_back(fb({neg(0.0, 0.0)}));
  gvla::refine_options opt;
  opt.max_iterations = 3;
  auto out = gvla::refine_segment(sam, critic, rgb, "q", make_segment("cube", rect_mask(0, 0, 4, 4)), opt);
  REQUIRE(out);
  CHECK(out->reason == gvla::refine_stop::iteration_limit);
  CHECK(out->iterations == 3);
  CHECK(out->resegmentations == 3);
  CHECK(out->clicks.size() == 3);
  CHECK(gvla::count_set(out->final_segment.mask) == 2 * 3);  // the third answer: 3x2

  opt.max_iterations = 0;
  scripted_critic untouched;
  auto zero = gvla::refine_segment(sam, untouched, rgb, "q", make_segment("cube", rect_mask(0, 0, 4, 4)), opt);
  REQUIRE(zero);
  CHECK(zero->reason == gvla::refine_stop::iteration_limit);
  CHECK(zero->iterations == 0);
  CHECK(untouched.calls == 0);

  opt.max_iterations = -1;
  auto neg_it = gvla::refine_segment(sam, untouched, rgb, "q", make_segment("c", rect_mask(0, 0, 1, 1)), opt);
  REQUIRE_FALSE(neg_it);
  CHECK(neg_it.error().code == gvla::perception_errc::invalid_settings);
}

TEST_CASE("refine: a refiner error keeps the best mask so far") {
  scripted_sam sam;
  sam.answers = {make_segment("cube", rect_mask(1, 1, 3, 3))};
  scripted_critic critic;
  critic.answers = {fb({neg(0.0, 0.0)}),
                    gvla::result<gvla::feedback>(gvla::make_error(gvla::perception_errc::bad_feedback, "model down"))};
  auto out = gvla::refine_segment(sam, critic, rgb, "q", make_segment("cube", rect_mask(0, 0, 4, 4)));
  REQUIRE(out);
  CHECK(out->reason == gvla::refine_stop::refiner_error);
  REQUIRE(out->stop_error.has_value());
  CHECK(out->stop_error->code == gvla::perception_errc::bad_feedback);
  CHECK(out->stop_error->message == "model down");
  CHECK(out->iterations == 2);
  CHECK(gvla::count_set(out->final_segment.mask) == 4);  // the re-segmented 2x2 mask
  CHECK(out->clicks.size() == 1);
}

TEST_CASE("refine: a refiner error on the first call keeps the initial mask") {
  scripted_sam sam;
  scripted_critic critic;
  critic.answers = {gvla::result<gvla::feedback>(gvla::make_error(gvla::perception_errc::no_points, "x"))};
  auto out = gvla::refine_segment(sam, critic, rgb, "q", make_segment("cube", rect_mask(0, 0, 4, 4)));
  REQUIRE(out);
  CHECK(out->reason == gvla::refine_stop::refiner_error);
  CHECK(gvla::count_set(out->final_segment.mask) == 16);
}

TEST_CASE("refine: clicks off the image or not finite are a refiner error") {
  const std::vector<gvla::click> bad = {neg(kW - 0.5, 0.0), neg(-0.51, 0.0), neg(0.0, kH - 0.5),
                                        neg(std::numeric_limits<double>::quiet_NaN(), 1.0)};
  for (const auto& b : bad) {
    scripted_sam sam;
    scripted_critic critic;
    critic.answers = {fb({pos(1.0, 1.0), b})};
    auto out = gvla::refine_segment(sam, critic, rgb, "q", make_segment("cube", rect_mask(0, 0, 4, 4)));
    REQUIRE(out);
    CHECK(out->reason == gvla::refine_stop::refiner_error);
    REQUIRE(out->stop_error);
    CHECK(out->stop_error->code == gvla::perception_errc::bad_feedback);
    CHECK(out->stop_error->index == 1u);
    CHECK(sam.seen_clicks.empty());
  }
  // The last pixel's far edge is excluded, its centre and near edge are fine.
  scripted_sam sam;
  sam.answers = {make_segment("cube", rect_mask(0, 0, 1, 1))};
  scripted_critic critic;
  critic.answers = {fb({neg(kW - 0.51, kH - 0.51), neg(-0.5, -0.5)})};
  auto ok = gvla::refine_segment(sam, critic, rgb, "q", make_segment("cube", rect_mask(0, 0, 4, 4)));
  REQUIRE(ok);
  CHECK(ok->reason == gvla::refine_stop::converged);
  CHECK(ok->resegmentations == 1);
}

TEST_CASE("refine: a re-segmentation of the wrong size is a segmenter error, not a read out of bounds") {
  scripted_sam sam;
  sam.answers = {make_segment("cube", rect_mask(0, 0, 2, 2, kW + 1, kH))};
  scripted_critic critic;
  critic.answers = {fb({neg(0.0, 0.0)})};
  auto out = gvla::refine_segment(sam, critic, rgb, "q", make_segment("cube", rect_mask(0, 0, 4, 4)));
  REQUIRE(out);
  CHECK(out->reason == gvla::refine_stop::segmenter_error);
  REQUIRE(out->stop_error);
  CHECK(out->stop_error->code == gvla::core_errc::shape_mismatch);
  CHECK(gvla::count_set(out->final_segment.mask) == 16);

  scripted_sam empty_sam;
  empty_sam.answers = {make_segment("cube", rect_mask(0, 0, 0, 0))};
  scripted_critic c2;
  c2.answers = {fb({neg(0.0, 0.0)})};
  auto e = gvla::refine_segment(empty_sam, c2, rgb, "q", make_segment("cube", rect_mask(0, 0, 4, 4)));
  REQUIRE(e);
  CHECK(e->reason == gvla::refine_stop::segmenter_error);
  CHECK(e->stop_error->code == gvla::perception_errc::empty_mask);

  scripted_sam failing;  // no answers: the fake returns an error
  scripted_critic c3;
  c3.answers = {fb({neg(0.0, 0.0)})};
  auto f = gvla::refine_segment(failing, c3, rgb, "q", make_segment("cube", rect_mask(0, 0, 4, 4)));
  REQUIRE(f);
  CHECK(f->reason == gvla::refine_stop::segmenter_error);
  CHECK(f->stop_error->message == "out of answers");
}

TEST_CASE("refine: a bad initial segment is an error") {
  scripted_sam sam;
  scripted_critic critic;
  auto r = gvla::refine_segment(sam, critic, rgb, "q", make_segment("cube", rect_mask(0, 0, 2, 2, kW, kH + 2)));
  REQUIRE_FALSE(r);
  CHECK(r.error().code == gvla::core_errc::shape_mismatch);
  auto e = gvla::refine_segment(sam, critic, rgb, "q", make_segment("cube", gvla::image<std::uint8_t>(kW, kH, 0)));
  REQUIRE_FALSE(e);
  CHECK(e.error().code == gvla::perception_errc::empty_mask);
}

TEST_CASE("segment_checked and segment_and_refine") {
  scripted_sam none;
  auto r = gvla::segment_checked(none, rgb, "q");
  REQUIRE_FALSE(r);
  CHECK(r.error().code == gvla::perception_errc::no_segments);

  scripted_sam wrong;
  wrong.first = {make_segment("a", rect_mask(0, 0, 2, 2)), make_segment("b", rect_mask(0, 0, 2, 2, 4, 4))};
  auto w = gvla::segment_checked(wrong, rgb, "q");
  REQUIRE_FALSE(w);
  CHECK(w.error().code == gvla::core_errc::shape_mismatch);
  CHECK(w.error().index == 1u);

  scripted_sam two;
  two.first = {make_segment("a", rect_mask(0, 0, 2, 2)), make_segment("b", rect_mask(4, 2, 8, 6))};
  two.answers = {make_segment("a", rect_mask(0, 0, 1, 2))};
  scripted_critic critic;
  critic.answers = {fb({neg(1.0, 0.0)}), fb({}), fb({})};
  auto outs = gvla::segment_and_refine(two, critic, rgb, "q");
  REQUIRE(outs);
  REQUIRE(outs->size() == 2);
  CHECK((*outs)[0].final_segment.label == "a");
  CHECK(gvla::count_set((*outs)[0].final_segment.mask) == 2);
  CHECK((*outs)[0].iterations == 2);
  CHECK((*outs)[1].final_segment.label == "b");
  CHECK((*outs)[1].iterations == 1);
  CHECK((*outs)[1].reason == gvla::refine_stop::converged);

  // The null refiner accepts at once.
  auto nr = gvla::segment_and_refine(two, gvla::no_refiner{}, rgb, "q");
  REQUIRE(nr);
  CHECK((*nr)[0].iterations == 1);
  CHECK((*nr)[0].reason == gvla::refine_stop::converged);
}

TEST_CASE("refine_options::validate: max_iterations, and both loops return the error") {
  using gvla::test::check_setting_error;
  constexpr auto bad = gvla::perception_errc::invalid_settings;
  CHECK(gvla::refine_options{}.validate());
  CHECK(gvla::refine_options{0}.validate());
  const gvla::refine_options o{-1};
  check_setting_error(o.validate(), bad, "refine_options::max_iterations");
  scripted_sam sam;
  sam.first = {make_segment("cube", rect_mask(0, 0, 4, 4))};
  scripted_critic critic;
  check_setting_error(gvla::refine_segment(sam, critic, rgb, "q", make_segment("cube", rect_mask(0, 0, 4, 4)), o), bad,
                      "refine_options::max_iterations");
  check_setting_error(gvla::segment_and_refine(sam, critic, rgb, "q", o), bad, "refine_options::max_iterations");
  CHECK(critic.calls == 0);
  CHECK(sam.calls == 0);
}
