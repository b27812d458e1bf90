// SPDX-License-Identifier: Apache-2.0
#include "gvla/perception/locate_stage.hpp"

#include "gvla/backends/fixed_locator.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/sim/synthetic_scene.hpp"

#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace {

/// A mask predictor that answers the label region under the first positive click (ground
/// truth of the synthetic scene), minus the regions under negative clicks; it records every prompt.
struct label_predictor {
  const gvla::image<std::uint8_t>* labels{nullptr};
  std::shared_ptr<std::vector<std::vector<gvla::click>>> prompts = std::make_shared<std::vector<std::vector<gvla::click>>>();
  std::shared_ptr<std::vector<bool>> had_previous = std::make_shared<std::vector<bool>>();
  std::shared_ptr<std::vector<bool>> had_depth = std::make_shared<std::vector<bool>>();

  [[nodiscard]] gvla::result<std::vector<gvla::scored_mask>> predict(const gvla::mask_frame& f,
                                                                     const gvla::mask_prompt& q) const {
    prompts->emplace_back(q.clicks.begin(), q.clicks.end());
    had_previous->push_back(!q.previous.empty());
    had_depth->push_back(f.has_depth());
    const gvla::click* pos = nullptr;
    for (const auto& c : q.clicks)
      if (c.positive) {
        pos = &c;
        break;
      }
    if (!pos) return gvla::make_error(gvla::perception_errc::bad_feedback, "no positive click");
    const auto at = [&](const Eigen::Vector2d& p) {
      return (*labels)(static_cast<int>(p.x() + 0.5), static_cast<int>(p.y() + 0.5));
    };
    const std::uint8_t want = at(pos->px);
    gvla::scored_mask m{gvla::image<std::uint8_t>(f.rgb.width(), f.rgb.height(), 0), 0.9};
    for (int y = 0; y < f.rgb.height(); ++y)
      for (int x = 0; x < f.rgb.width(); ++x) m.mask(x, y) = (*labels)(x, y) == want ? 255 : 0;
    std::vector<gvla::scored_mask> out;
    out.push_back(std::move(m));
    return out;
  }
};

/// Answers a fixed result for every prediction (errors, wrong sizes, empty masks).
struct canned_predictor {
  std::function<gvla::result<std::vector<gvla::scored_mask>>(const gvla::mask_frame&, const gvla::mask_prompt&)> fn;
  [[nodiscard]] gvla::result<std::vector<gvla::scored_mask>> predict(const gvla::mask_frame& f,
                                                                     const gvla::mask_prompt& q) const {
    return fn(f, q);
  }
};

struct failing_locator {
  [[nodiscard]] gvla::result<gvla::location_answer> locate_objects(gvla::image_view<gvla::rgb8>, std::string_view) const {
    return gvla::make_error(gvla::backend_errc::unavailable, "VLM down");
  }
};

/// A point locator that knows where the target is in the full image (`truth_px`) and answers
/// it in the coordinates of whatever view it is shown (the full image or a crop): it has a
/// `bias_px` error on the full view and none on crops, as a VLM that sees better when zoomed.
struct zooming_locator {
  const gvla::image<gvla::rgb8>* full{nullptr};
  Eigen::Vector2d truth_px{0, 0};
  Eigen::Vector2d bias_px{0, 0};
  bool fail_on_crops{false};
  [[nodiscard]] gvla::result<std::vector<Eigen::Vector2d>> locate(gvla::image_view<gvla::rgb8> view, std::string_view) const {
    // The view's offset in the full image, from its data pointer.
    const auto offset = static_cast<std::ptrdiff_t>(view.data() - full->view().data());
    const int x0 = static_cast<int>(offset % full->width()), y0 = static_cast<int>(offset / full->width());
    const bool whole = view.width() == full->width() && view.height() == full->height();
    if (!whole && fail_on_crops) return gvla::make_error(gvla::backend_errc::timeout, "slow VLM");
    const Eigen::Vector2d p = truth_px + (whole ? bias_px : Eigen::Vector2d(0, 0)) - Eigen::Vector2d(x0, y0);
    return std::vector<Eigen::Vector2d>{gvla::pixel_to_normalized(p, view.width(), view.height())};
  }
};

struct one_negative_critic {
  mutable int calls{0};
  [[nodiscard]] gvla::result<gvla::feedback> refine(gvla::image_view<gvla::rgb8>, std::string_view,
                                                    const gvla::object_mask&, std::span<const gvla::click>) const {
    ++calls;
    if (calls == 1) return gvla::feedback{{gvla::click{Eigen::Vector2d(1.0, 1.0), false}}, false};
    return gvla::feedback{{}, true};
  }
};

struct locate_fixture {
  gvla::sim::scene scene = gvla::sim::render(gvla::sim::scene_config::tabletop(160, 120, 7));
  gvla::rgbd_view<float> frame{scene.rgb.view(), scene.depth_view_m(), scene.cam};

  /// The pixel of object i's label region nearest its label centroid.
  [[nodiscard]] Eigen::Vector2d centre_px(std::size_t i) const {
    const auto want = static_cast<std::uint8_t>(i + 1);
    Eigen::Vector2d sum(0, 0);
    double n = 0;
    for (int y = 0; y < scene.labels.height(); ++y)
      for (int x = 0; x < scene.labels.width(); ++x)
        if (scene.labels(x, y) == want) {
          sum += Eigen::Vector2d(x, y);
          n += 1;
        }
    REQUIRE(n > 0);
    const Eigen::Vector2d c = sum / n;
    Eigen::Vector2d best(0, 0);
    double best_d = 1e18;
    for (int y = 0; y < scene.labels.height(); ++y)
      for (int x = 0; x < scene.labels.width(); ++x)
        if (scene.labels(x, y) == want && (Eigen::Vector2d(x, y) - c).squaredNorm() < best_d) {
          best_d = (Eigen::Vector2d(x, y) - c).squaredNorm();
          best = Eigen::Vector2d(x, y);
        }
    return best;
  }

  [[nodiscard]] gvla::fixed_locator clicks(std::vector<std::size_t> objects) const {
    std::vector<gvla::fixed_locator::pixel_object> objs;
    for (std::size_t k = 0; k < objects.size(); ++k)
      objs.push_back({scene.config.objects[objects[k]].label, {centre_px(objects[k])},
                      k == 0 ? gvla::object_role::target : gvla::object_role::other});
    auto l = gvla::fixed_locator::from_pixels(std::move(objs), scene.rgb.width(), scene.rgb.height());
    REQUIRE(l.has_value());
    return *l;
  }

  [[nodiscard]] std::size_t label_pixels(std::size_t i) const {
    std::size_t n = 0;
    for (const std::uint8_t v : scene.labels.storage()) n += v == i + 1 ? 1u : 0u;
    return n;
  }
};

[[nodiscard]] gvla::result<std::vector<gvla::scored_mask>> masks_of(int w, int h, std::vector<double> scores, int fill_x = -1) {
  std::vector<gvla::scored_mask> out;
  for (std::size_t k = 0; k < scores.size(); ++k) {
    gvla::scored_mask m{gvla::image<std::uint8_t>(w, h, 0), scores[k]};
    if (fill_x >= 0) m.mask(fill_x + static_cast<int>(k), 0) = 1;
    out.push_back(std::move(m));
  }
  return out;
}

}  // namespace

static_assert(gvla::mask_predictor<label_predictor>);
static_assert(gvla::object_locator<gvla::asm_text_locator>);
static_assert(gvla::point_locator<zooming_locator> && !gvla::object_locator<zooming_locator>);
static_assert(gvla::is_point_front_end_v<gvla::point_front_end<gvla::fixed_locator, label_predictor>>);
static_assert(!gvla::is_point_front_end_v<label_predictor>);

namespace {
// Near misses of the contract: not mask predictors.
struct mutable_predictor {  // predict is not const
  gvla::result<std::vector<gvla::scored_mask>> predict(const gvla::mask_frame&, const gvla::mask_prompt&);
};
struct object_mask_predictor {  // answers object masks, not scored masks
  gvla::result<std::vector<gvla::object_mask>> predict(const gvla::mask_frame&, const gvla::mask_prompt&) const;
};
struct clicks_only_predictor {  // takes bare clicks, not a prompt
  gvla::result<std::vector<gvla::scored_mask>> predict(const gvla::mask_frame&, std::span<const gvla::click>) const;
};
struct untyped_locator {  // answers raw text, not a location answer
  gvla::result<std::string> locate_objects(gvla::image_view<gvla::rgb8>, std::string_view) const;
};
}  // namespace
static_assert(!gvla::mask_predictor<mutable_predictor>);
static_assert(!gvla::mask_predictor<object_mask_predictor>);
static_assert(!gvla::mask_predictor<clicks_only_predictor>);
static_assert(!gvla::object_locator<untyped_locator>);

TEST_CASE("locate_stage: points -> masks on the synthetic scene, the others' points as negatives") {
  locate_fixture f;
  label_predictor pred{&f.scene.labels};
  const auto loc = f.clicks({0, 1});  // the green block (target), the red mat
  const auto p = gvla::locate_stage(loc, pred, gvla::no_refiner{}, f.frame, "put the green block on the red mat");
  INFO((p.failure ? p.failure->what() : std::string("ok")));
  REQUIRE(p.ok());
  REQUIRE(p.report.segments.size() == 2);
  CHECK(p.report.segments[0].label == "green block");
  CHECK(p.report.segments[0].role == gvla::object_role::target);
  CHECK(p.report.segments[1].role == gvla::object_role::other);
  CHECK(gvla::count_set(p.report.segments[0].mask) == f.label_pixels(0));
  CHECK(gvla::count_set(p.report.segments[1].mask) == f.label_pixels(1));
  CHECK(p.report.segments[0].score == doctest::Approx(0.9));
  REQUIRE(p.report.located.size() == 2);
  CHECK((p.report.located[0].points_px[0] - f.centre_px(0)).norm() < 1e-9);
  // Each prompt: the object's own click positive, the other's negative; the depth reached the predictor.
  REQUIRE(pred.prompts->size() == 2);
  REQUIRE((*pred.prompts)[0].size() == 2);
  CHECK((*pred.prompts)[0][0].positive);
  CHECK(!(*pred.prompts)[0][1].positive);
  CHECK(((*pred.prompts)[0][1].px - f.centre_px(1)).norm() < 1e-9);
  REQUIRE((*pred.prompts)[1].size() == 2);  // the mat: its own click, then the block's as negative
  CHECK(!(*pred.prompts)[1][1].positive);
  CHECK(((*pred.prompts)[1][1].px - f.centre_px(0)).norm() < 1e-9);
  CHECK((*pred.had_depth)[0]);
  CHECK(p.report.warnings.empty());

  SUBCASE("an object's own negative points") {
    label_predictor pred2{&f.scene.labels};
    auto loc2 = loc;
    loc2.answer.objects[0].negatives_n.push_back(Eigen::Vector2d(0.1, 0.2));
    const auto q = gvla::locate_stage(loc2, pred2, gvla::no_refiner{}, f.frame, "x");
    REQUIRE(q.ok());
    REQUIRE((*pred2.prompts)[0].size() == 3);
    CHECK(!(*pred2.prompts)[0][1].positive);
    CHECK(((*pred2.prompts)[0][1].px - gvla::normalized_to_pixel(Eigen::Vector2d(0.1, 0.2), 160, 120)).norm() < 1e-9);
    CHECK((*pred2.prompts)[1].size() == 2);  // the mat: its own click, the block's as negative
    loc2.answer.objects[0].negatives_n.push_back(Eigen::Vector2d(2.0, 0.2));
    const auto bad = gvla::locate_stage(loc2, pred2, gvla::no_refiner{}, f.frame, "x");
    REQUIRE(!bad.ok());
    CHECK(bad.failure->error.code == gvla::perception_errc::bad_feedback);
  }
  SUBCASE("without negatives") {
    label_predictor pred2{&f.scene.labels};
    gvla::locate_options o;
    o.others_as_negative = false;
    const auto q = gvla::locate_stage(loc, pred2, gvla::no_refiner{}, f.frame, "x", o);
    REQUIRE(q.ok());
    CHECK((*pred2.prompts)[0].size() == 1);
  }
  SUBCASE("uint16 depth reaches the predictor in metres") {
    gvla::rgbd_view<std::uint16_t> mm{f.scene.rgb.view(), f.scene.depth_view_mm(), f.scene.cam};
    float seen = 0;
    canned_predictor cp{[&](const gvla::mask_frame& mf, const gvla::mask_prompt&) {
      seen = mf.depth_m(80, 60);
      return masks_of(160, 120, {1.0}, 3);
    }};
    const auto q = gvla::locate_stage(loc, cp, gvla::no_refiner{}, mm, "x");
    REQUIRE(q.ok());
    CHECK(seen == doctest::Approx(f.scene.depth_mm(80, 60) / 1000.0f));
  }
  SUBCASE("through point_front_end") {
    gvla::point_front_end<gvla::fixed_locator, label_predictor> fe{loc, label_predictor{&f.scene.labels}};
    const auto q = gvla::locate_stage(fe, gvla::no_refiner{}, f.frame, "x");
    REQUIRE(q.ok());
    CHECK(q.report.segments.size() == 2);
  }
}

TEST_CASE("locate_stage: a scripted VLM text gives its warnings and texts in the report") {
  locate_fixture f;
  const Eigen::Vector2d c = gvla::pixel_to_normalized(f.centre_px(0), 160, 120);
  char buf[128];
  std::snprintf(buf, sizeof buf, "<ans>[[green block, (%.3f, %.3f)]]</ans>", c.x(), c.y());
  gvla::asm_text_locator loc{std::string("Sure! ") + buf, {}};
  const auto p = gvla::locate_stage(loc, label_predictor{&f.scene.labels}, gvla::no_refiner{}, f.frame, "pick it");
  INFO((p.failure ? p.failure->what() : std::string("ok")));
  REQUIRE(p.ok());
  REQUIRE(p.report.texts.size() == 1);
  CHECK(p.report.texts[0] == loc.text);
  CHECK(p.report.segments.at(0).label == "green block");
  CHECK(gvla::count_set(p.report.segments[0].mask) == f.label_pixels(0));

  SUBCASE("an unparsable text fails at locate with the parser's code") {
    gvla::asm_text_locator bad{"I cannot see any block.", {}};
    const auto q = gvla::locate_stage(bad, label_predictor{&f.scene.labels}, gvla::no_refiner{}, f.frame, "pick it");
    REQUIRE(!q.ok());
    CHECK(q.failure->step == "locate");
    CHECK(std::string(q.failure->error.code.category().name()) == "gvla.parse");
  }
}

TEST_CASE("locate_stage: zoom-in re-localisation with a point locator") {
  locate_fixture f;
  zooming_locator loc{&f.scene.rgb, f.centre_px(2), Eigen::Vector2d(9, -7)};
  gvla::locate_options o;
  o.zoom = true;
  const auto p = gvla::locate_stage(loc, label_predictor{&f.scene.labels}, gvla::no_refiner{}, f.frame, "the blue block", o);
  INFO((p.failure ? p.failure->what() : std::string("ok")));
  REQUIRE(p.ok());
  REQUIRE(p.report.located.size() == 1);
  CHECK(p.report.located[0].label == "target");
  REQUIRE(p.report.located[0].zoom.size() == 1);
  CHECK(p.report.located[0].zoom[0].steps.size() == 3);
  // The biased first answer is corrected on the crops.
  CHECK((p.report.located[0].points_px[0] - f.centre_px(2)).norm() < 0.6);
  CHECK(gvla::count_set(p.report.segments[0].mask) == f.label_pixels(2));

  SUBCASE("a zoom that fails keeps the first estimate, with a warning") {
    zooming_locator slow = loc;
    slow.fail_on_crops = true;
    slow.bias_px = Eigen::Vector2d(1, 0);
    const auto q = gvla::locate_stage(slow, label_predictor{&f.scene.labels}, gvla::no_refiner{}, f.frame, "x", o);
    REQUIRE(q.ok());
    REQUIRE(q.report.warnings.size() == 1);
    CHECK(q.report.warnings[0].find("stopped early") != std::string::npos);
    CHECK((q.report.located[0].points_px[0] - (f.centre_px(2) + Eigen::Vector2d(1, 0))).norm() < 0.6);
  }
  SUBCASE("zoom off: the locator's first answer") {
    const auto q = gvla::locate_stage(loc, label_predictor{&f.scene.labels}, gvla::no_refiner{}, f.frame, "x");
    REQUIRE(q.ok());
    CHECK(q.report.located[0].zoom.empty());
    CHECK((q.report.located[0].points_px[0] - (f.centre_px(2) + Eigen::Vector2d(9, -7))).norm() < 0.6);
  }
  SUBCASE("zoom with a locator that only answers objects is a settings failure") {
    const auto q = gvla::locate_stage(f.clicks({0}), label_predictor{&f.scene.labels}, gvla::no_refiner{}, f.frame, "x", o);
    REQUIRE(!q.ok());
    CHECK(q.failure->step == "settings");
    CHECK(q.failure->error.code == gvla::perception_errc::invalid_settings);
  }
}

TEST_CASE("locate_stage: the click loop goes back to the mask predictor with the previous mask") {
  locate_fixture f;
  label_predictor pred{&f.scene.labels};
  one_negative_critic critic;
  const auto p = gvla::locate_stage(f.clicks({0}), pred, critic, f.frame, "x");
  REQUIRE(p.ok());
  REQUIRE(p.report.refinement.size() == 1);
  CHECK(p.report.refinement[0].resegmentations == 1);
  CHECK(critic.calls == 2);
  REQUIRE(pred.prompts->size() == 2);
  // The second prompt: the object's click, then the critic's negative click, with the previous mask.
  REQUIRE((*pred.prompts)[1].size() == 2);
  CHECK((*pred.prompts)[1][0].positive);
  CHECK(!(*pred.prompts)[1][1].positive);
  CHECK(!(*pred.had_previous)[0]);
  CHECK((*pred.had_previous)[1]);
}

TEST_CASE("locate_stage: multimask keeps the best scored mask") {
  locate_fixture f;
  gvla::locate_options o;
  o.multimask = true;
  bool asked = false;
  canned_predictor cp{[&](const gvla::mask_frame&, const gvla::mask_prompt& q) {
    asked = q.multimask;
    return masks_of(160, 120, {0.2, 0.8, 0.5}, 10);
  }};
  const auto p = gvla::locate_stage(f.clicks({0}), cp, gvla::no_refiner{}, f.frame, "x", o);
  REQUIRE(p.ok());
  CHECK(asked);
  CHECK(p.report.segments[0].score == doctest::Approx(0.8));
  CHECK(p.report.segments[0].mask(11, 0) == 1);
  o.multimask = false;
  const auto q = gvla::locate_stage(f.clicks({0}), cp, gvla::no_refiner{}, f.frame, "x", o);
  REQUIRE(q.ok());
  CHECK(q.report.segments[0].score == doctest::Approx(0.2));  // the first, as the predictor ordered them
}

TEST_CASE("locate_stage: every bad input and model failure is a failure with its step and code") {
  locate_fixture f;
  label_predictor pred{&f.scene.labels};
  const auto loc = f.clicks({0, 1});
  const auto fails = [](const gvla::stage_result<gvla::perceive_report>& r, std::string_view step, std::error_code code) {
    REQUIRE(!r.ok());
    CHECK(r.failure->step == step);
    CHECK(r.failure->error.code == code);
  };
  SUBCASE("no RGB image") {
    gvla::rgbd_view<float> bad{{}, f.scene.depth_view_m(), f.scene.cam};
    fails(gvla::locate_stage(loc, pred, gvla::no_refiner{}, bad, "x"), "input", gvla::core_errc::empty_input);
  }
  SUBCASE("depth of another size") {
    gvla::image<float> small(80, 60, 1.0f);
    gvla::rgbd_view<float> bad{f.scene.rgb.view(), gvla::depth_view<float>(small.view()), f.scene.cam};
    fails(gvla::locate_stage(loc, pred, gvla::no_refiner{}, bad, "x"), "input", gvla::core_errc::shape_mismatch);
  }
  SUBCASE("colour only: no depth reaches the predictor, and that is fine") {
    gvla::rgbd_view<float> rgb_only{f.scene.rgb.view(), {}, f.scene.cam};
    const auto r = gvla::locate_stage(loc, pred, gvla::no_refiner{}, rgb_only, "x");
    REQUIRE(r.ok());
    CHECK(!(*pred.had_depth)[0]);
  }
  SUBCASE("bad settings") {
    gvla::locate_options o;
    o.max_objects = 0;
    fails(gvla::locate_stage(loc, pred, gvla::no_refiner{}, f.frame, "x", o), "settings",
          gvla::perception_errc::invalid_settings);
    o = {};
    o.zoom_settings.rounds = 0;
    fails(gvla::locate_stage(loc, pred, gvla::no_refiner{}, f.frame, "x", o), "settings",
          gvla::perception_errc::invalid_settings);
  }
  SUBCASE("the locator's error") {
    fails(gvla::locate_stage(failing_locator{}, pred, gvla::no_refiner{}, f.frame, "x"), "locate",
          gvla::backend_errc::unavailable);
  }
  SUBCASE("no object, an object without points, a point outside [0, 1] or NaN") {
    gvla::fixed_locator none;
    fails(gvla::locate_stage(none, pred, gvla::no_refiner{}, f.frame, "x"), "locate", gvla::perception_errc::no_points);
    gvla::fixed_locator empty_obj;
    empty_obj.answer.objects.push_back({"cup", gvla::object_role::target, {}});
    fails(gvla::locate_stage(empty_obj, pred, gvla::no_refiner{}, f.frame, "x"), "locate", gvla::perception_errc::no_points);
    for (const Eigen::Vector2d& bad : {Eigen::Vector2d(1.5, 0.5), Eigen::Vector2d(0.5, -0.1),
                                      Eigen::Vector2d(std::nan(""), 0.5)}) {
      gvla::fixed_locator off = loc;
      off.answer.objects[1].points_n.push_back(bad);
      const auto r = gvla::locate_stage(off, pred, gvla::no_refiner{}, f.frame, "x");
      fails(r, "locate", gvla::perception_errc::bad_feedback);
      CHECK(r.failure->error.index == 1u);
    }
  }
  SUBCASE("the target's prediction fails: error, no mask, wrong size, empty mask") {
    const auto with = [&](canned_predictor cp, std::error_code code) {
      fails(gvla::locate_stage(loc, cp, gvla::no_refiner{}, f.frame, "x"), "predict", code);
    };
    with({[](const gvla::mask_frame&, const gvla::mask_prompt&) -> gvla::result<std::vector<gvla::scored_mask>> {
           return gvla::make_error(gvla::backend_errc::timeout, "SAM timed out");
         }},
         gvla::backend_errc::timeout);
    with({[](const gvla::mask_frame&, const gvla::mask_prompt&) { return masks_of(160, 120, {}); }},
         gvla::perception_errc::no_segments);
    with({[](const gvla::mask_frame&, const gvla::mask_prompt&) { return masks_of(159, 120, {1.0}, 0); }},
         gvla::core_errc::shape_mismatch);
    with({[](const gvla::mask_frame&, const gvla::mask_prompt&) { return masks_of(160, 120, {1.0}); }},
         gvla::perception_errc::empty_mask);
  }
  SUBCASE("another object's prediction fails: dropped with a warning") {
    int calls = 0;
    canned_predictor cp{[&](const gvla::mask_frame&, const gvla::mask_prompt&) {
      return ++calls == 1 ? masks_of(160, 120, {1.0}, 5) : masks_of(160, 120, {1.0});
    }};
    const auto r = gvla::locate_stage(loc, cp, gvla::no_refiner{}, f.frame, "x");
    REQUIRE(r.ok());
    CHECK(r.report.segments.size() == 1);
    CHECK(r.report.located.size() == 1);
    REQUIRE(r.report.warnings.size() == 1);
    CHECK(r.report.warnings[0].find("red mat") != std::string::npos);
  }
  SUBCASE("more objects than max_objects: the rest dropped with a warning") {
    gvla::locate_options o;
    o.max_objects = 1;
    const auto r = gvla::locate_stage(loc, pred, gvla::no_refiner{}, f.frame, "x", o);
    REQUIRE(r.ok());
    CHECK(r.report.segments.size() == 1);
    CHECK(r.report.warnings.size() == 1);
  }
}

TEST_CASE("fixed_locator: pixels checked against the image") {
  using po = gvla::fixed_locator::pixel_object;
  CHECK(gvla::fixed_locator::from_pixels({}, 10, 10).error().code == gvla::perception_errc::no_points);
  CHECK(gvla::fixed_locator::from_pixels({po{"a", {}}}, 10, 10).error().code == gvla::perception_errc::no_points);
  CHECK(gvla::fixed_locator::from_pixels({po{"a", {{10.0, 0.0}}}}, 10, 10).error().code ==
        gvla::perception_errc::bad_feedback);
  // The image's extent is that of the pixels, centres at integers: [-0.5, 9.5) here.
  CHECK(gvla::fixed_locator::from_pixels({po{"a", {{9.5, 0.0}}}}, 10, 10).error().code ==
        gvla::perception_errc::bad_feedback);
  CHECK(gvla::fixed_locator::from_pixels({po{"a", {{0.0, -0.51}}}}, 10, 10).error().code ==
        gvla::perception_errc::bad_feedback);
  const auto edges = gvla::fixed_locator::from_pixels({po{"a", {{-0.5, -0.5}, {9.4, 9.4}}}}, 10, 10);
  REQUIRE(edges.has_value());
  CHECK(edges->answer.objects[0].points_n[0] == Eigen::Vector2d(0.0, 1.0));
  CHECK(gvla::fixed_locator::from_pixels({po{"a", {{std::nan(""), 0.0}}}}, 10, 10).error().code ==
        gvla::perception_errc::bad_feedback);
  CHECK(gvla::fixed_locator::from_pixels({po{"a", {{1.0, 1.0}}}}, 0, 10).error().code == gvla::core_errc::invalid_argument);
  CHECK(gvla::fixed_locator::from_pixels({po{"a", {{1.0, 1.0}}, gvla::object_role::target, {{-1.0, 1.0}}}}, 10, 10)
            .error()
            .code == gvla::perception_errc::bad_feedback);
  const auto l = gvla::fixed_locator::from_pixels({po{"a", {{0.0, 9.0}, {9.0, 0.0}}}}, 10, 10);
  REQUIRE(l.has_value());
  // Pixel (0, 9) is the bottom-left pixel centre: normalised (0.05, 0.05).
  CHECK((l->answer.objects[0].points_n[0] - Eigen::Vector2d(0.05, 0.05)).norm() < 1e-12);
  CHECK((gvla::normalized_to_pixel(l->answer.objects[0].points_n[1], 10, 10) - Eigen::Vector2d(9.0, 0.0)).norm() < 1e-12);
}
