// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief `region_grow_predictor`: the embedded, weight-free `mask_predictor` for RGB-D
/// frames. A baseline, not a model: the mask is the region grown from the positive clicks
/// over the frame's points, stopped by the cues a depth camera gives without learning.
///
/// How it predicts, on a frame with depth (`mask_frame::has_depth()`):
///  1. **Points and normals.** Every valid depth pixel is back-projected with the frame's
///     camera (optical frame). Normals come from the organised cloud: the horizontal and
///     vertical 3D differences of neighbouring pixels (differences across a depth jump are
///     left out) are summed over a `(2 normal_radius_px + 1)^2` window and crossed, then
///     turned to face the camera (for step 3' only).
///  2. **The supporting plane.** RANSAC over a grid of the whole frame's valid pixels (every
///     `plane_sample_stride_px`-th pixel, `std::mt19937` seeded with `plane_seed`; a sample
///     counts when it is within `plane_band_m` of the hypothesis and its normal — the cross
///     product of central differences `normal_radius_px` apart — within `plane_normal_deg`
///     of the hypothesis'), then a least-squares
///     refit on the inliers. When it holds at least `plane_min_fraction` of the samples, every
///     pixel within `plane_band_m` of it, or beyond it (the side away from the camera), is a
///     plane pixel, and regions are not grown into plane pixels.
///     **A click on the plane** (its seed pixel is a plane pixel) grows *over* the plane: that
///     seed's region is the plane's part connected to the click, bounded like any other
///     region (objects standing on it are left out by their depth jumps and concave folds).
///  3. **Growing over surface patches** (`surface_patches`, the default, on frames with depth
///     when no click lies on the plane). The window's valid pixels off the plane are cut into
///     patches: the parts of `patch_px`-square cells (on the frame's pixel grid) connected by
///     steps that pass the depth test below, with colours within `patch_colour_step` of the
///     part's first pixel (a cell across a colour edge is split there). Each patch with at
///     least `patch_min_points` points gets the least-squares plane of its points, then a
///     smoothed normal: the plane fitted to it and to its neighbours (patches
///     holding a depth-connected 4-neighbour pixel pair) whose own normals are within
///     `smooth_deg`, so that a normal rests on some hundred points rather than a window of
///     noisy differences. One region per click grows breadth first over the patch graph (the
///     click's patch first; first claim wins, ties: the click given first); a region takes a
///     neighbouring patch when their mean colours differ by at most `patch_colour_step` and
///     their normals by at most `patch_fold_deg`, or the bend between them is convex
///     (`(n_a - n_b) . (c_a - c_b) > 0`, LCCP's criterion) and within `convex_deg`. A patch
///     too small for a normal is taken but not grown from, so fragments along an object's
///     outline do not bridge it to its neighbour. The pixels of the claimed patches then go to
///     the click nearest along the surface (breadth first over them from all clicks at once),
///     so that a negative click's region and a positive one part between the clicks, not at a
///     cell's edge. The colour is a loose cue here (prints of moderate contrast stay in);
///     touching objects part at the concave fold between them.
///     **An object standing apart** (`isolated_extent_m`, 0.25 m by default; 0 turns it
///     off): when a positive click's depth-connected part (its patch and every patch joined
///     to it over depth-continuous pixels, off the plane) holds no negative click's region and
///     its points fit in a box whose diagonal is at most `isolated_extent_m`, the whole part
///     is in the mask (other positive clicks on it add nothing), across its folds and colour edges (a box's print, a bottle's
///     label). A part that reaches an edge of the window that is not the box's is grown
///     again in a wider window first. The prior this encodes: a small thing alone on the
///     table is one object. So two touching objects standing apart together (a red box
///     against a blue one) are one region unless a negative click on the other parts them,
///     or the rule is off.
///     With `surface_patches` off, or when a click lies on the plane, step 3' grows over pixels.
///  3'. **Growing over pixels.** One region per click, all grown at the same time, breadth first
///     (4- or 8-neighbours, `connectivity`); a pixel belongs to the first region that reaches
///     it (ties: the click given first). A step from pixel p to its neighbour q is taken when
///     q has valid depth, is not a plane pixel (see 2), lies in the box (when given), and
///      - **depth:** the 3D distance `|P_q - P_p|` is at most `depth_jump_rel * z_p` (times
///        √2 for a diagonal step);
///      - **normals:** the normals half a window before p and half a window after q
///        (`normal_radius_px` pixels along the step, so that two independent windows are
///        compared and the whole bend between them shows) differ by at most `fold_deg` where
///        the surface turns concave (`(n_b - n_a) . (P_b - P_a) < 0`: where an object meets
///        another one or the table), or by at most `convex_deg` where it turns convex (the edges
///        of a box, a cylinder's side; 180 by default: convex bends never stop a region);
///        curved surfaces still grow, their normals change little over a window;
///      - **colour:** the colours (box-filtered over `(2 colour_radius_px + 1)^2`) of p and q
///        differ by at most `colour_step`, and q's colour is within `colour_from_click` of the
///        click's (Euclidean distances in 8-bit RGB).
///     Pixels without valid depth are reached from the region up to `invalid_hops` steps deep,
///     by the colour test alone; a step from them back onto depth is checked against the last
///     pixel with depth before them (the depth test, scaled by the steps).
///     The regions grow in a window: the clicks' bounding box widened by `roi_margin_px` (within
///     the box, when given). When the mask reaches an edge of the window that is not the
///     box's or the image's, the window's margin is doubled and the regions are grown again,
///     so the result is the one of the whole image while the work stays near the object.
///  4. **The mask** is the union of the positive clicks' regions; holes enclosed by it
///     (pixels not connected to the region's bounding box border through unclaimed pixels)
///     are filled unless they are plane pixels or belong to another click's region.
///     **Negative clicks** grow competing regions: what they reach first is not in the mask.
///  5. **The colour cut** (`colour_cut_iterations`, 3 by default; 0 turns it off): the mask
///     is refined by GrabCut (`colour_cut`, perception/colour_cut.hpp) over a trimap made from
///     it. Certain foreground: the mask's pixels at least `colour_cut_core_px` inside it
///     (Chebyshev) and the discs of radius `colour_cut_click_px` around the positive clicks
///     (each disc cut at the midline to the nearest click of the other kind);
///     probable foreground: the rest of the mask; probable background: the band around the
///     mask's bounding box (`colour_cut_margin` times its longer side, plus 10 px; inside
///     the box when given); certain background: everything else, the negative clicks'
///     regions and discs. The colour models read the band and a ring `colour_cut_context`
///     times the band's width around it. The mask is then the cut's foreground connected to
///     a positive click by steps between `connectivity` neighbours that pass the depth test
///     of step 3' (pixels without depth are stepped through, the next step is checked
///     against the last pixel with depth), so a part of the same colour behind a depth jump
///     is not taken. What this adds: the parts of an object the region stopped short of (at
///     a fold, a print, along its outline) when their colours are the region's and not the
///     surroundings'. What it cannot do: part two touching objects of the same colours
///     without a depth jump, or keep out a neighbour the region already leaked into.
///     When the cut cannot run (the grown mask covers the whole image, so nothing is
///     background; or the band holds more than `colour_cut_options::max_nodes` = 2^22 pixels,
///     a bound on its memory), the grown mask stays and `region_grow_result::colour_cut`
///     says why.
///
/// Colour-only frames (no depth or no camera): with `colour_fallback` (the default) the
/// regions grow by the colour test alone, with `colour_only_from_click` in place of
/// `colour_from_click` (colour is the only cue there, so it is tighter); without it the prediction is refused with
/// `core_errc::no_valid_depth`.
///
/// The defaults were tuned on the shared real frames (README, "Masks from clicks"); the same
/// values serve every frame.
///
/// Prompt: the box, when set, bounds every region; `mask_prompt::previous` is **ignored**
/// (the prediction is a function of the frame and the clicks; refine by adding clicks);
/// `multimask` is ignored (one mask is returned).
///
/// Score: computed for the grown mask (before step 5): the share of its boundary (4-neighbour pairs of a mask pixel and a pixel
/// outside it, the image border excluded) that a geometric cue closes — a depth jump, a
/// concave fold (over patches: the fold test between the two pixels' patches), the plane,
/// another click's region — rather than colour, missing depth or
/// the box. 1.0 for a mask closed by geometry alone; low for a region that leaked or was cut
/// by colour only.
///
/// Errors: `perception_errc::invalid_settings` (the settings, naming the field);
/// `core_errc::empty_input` (no colour image); `core_errc::too_large` (an image side above
/// `max_image_side`, more than `max_pixels` pixels, more than `max_clicks` clicks);
/// `core_errc::shape_mismatch` (depth, camera or previous mask of another size than the
/// colour); `core_errc::invalid_argument` (intrinsics not finite, or focal lengths not > 0); `perception_errc::bad_feedback` (a click non-finite or off the image, index =
/// the click; no positive click; a positive click outside the box; a positive and a
/// negative click on the same pixel, index = the later one);
/// `core_errc::out_of_range` (a box that is empty or not inside the image);
/// `core_errc::no_valid_depth` (a frame with no valid depth pixel; a positive click with no
/// valid depth within `click_search_px`, index = the click; no depth and no
/// `colour_fallback`).
///
/// Cost: steps 1-4 are linear in the pixels (a few passes over the image plus the regions);
/// step 5 adds a minimum cut over the band (tens to hundreds of milliseconds on a 1280 x 720
/// frame, more for a large or leaking mask; see the README). Deterministic.
/// Measured in the README (1280 x 720, Release). Thread-safety: `predict` is const and keeps
/// no state; concurrent calls are safe. Memory: each call allocates its frame-sized buffers
/// and frees them on return; where page faults are dear (VMs), a loop of calls runs up to a
/// third faster when the allocator keeps freed memory (README, "Page faults").
///
/// Example:
/// ```
/// gvla::region_grow_predictor p;
/// const gvla::click c{{412.0, 230.0}, true};
/// gvla::mask_frame f{rgb, depth_m, cam};
/// auto masks = p.predict(f, gvla::mask_prompt{std::span(&c, 1)});  // masks->front().mask
/// ```

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/geometry/mask_sampling.hpp"
#include "gvla/perception/colour_cut.hpp"
#include "gvla/perception/mask_predictor.hpp"
#include "gvla/perception/object_mask.hpp"

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numbers>
#include <optional>
#include <random>
#include <span>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Settings of `region_grow_predictor` (see the file doc for what each bounds).
struct region_grow_options {
  int connectivity{4};              ///< neighbours of a pixel: 4 or 8
  double depth_jump_rel{0.015};     ///< largest 3D step between neighbours, times the depth, in (0, 1]
  int normal_radius_px{8};          ///< half width of the normal window, pixels, in [1, 32]
  double fold_deg{40.0};            ///< largest normal change at a concave fold, degrees, in [0, 180]
  double convex_deg{180.0};          ///< largest normal change where the surface turns convex, degrees, in [fold_deg, 180]
  int colour_radius_px{1};          ///< half width of the colour box filter, pixels, in [0, 16]
  double colour_step{36.0};         ///< largest colour distance between neighbours (8-bit RGB), in (0, 442]
  double colour_from_click{160.0};  ///< largest colour distance to the click's colour, in (0, 442]
  double colour_only_from_click{60.0};  ///< the same on colour-only frames (colour is the only cue there), in (0, 442]
  int invalid_hops{0};              ///< steps into pixels without depth, in [0, 64]
  int click_search_px{6};           ///< a click without depth snaps to the nearest valid pixel within this radius, in [0, 64]
  bool remove_plane{true};          ///< find the supporting plane and keep regions off it
  double plane_band_m{0.008};       ///< plane pixels: within this distance of the plane, metres, in (0, 1]
  double plane_normal_deg{30.0};    ///< RANSAC samples: normal within this angle of the plane's, degrees, in (0, 90]
  double plane_min_fraction{0.15};  ///< the plane must hold this share of the samples, in (0, 1]
  int plane_iterations{200};        ///< RANSAC hypotheses, in [1, 100000]
  int plane_sample_stride_px{6};    ///< RANSAC sample grid, pixels, in [1, 64]
  std::uint32_t plane_seed{42};     ///< RANSAC's `std::mt19937` seed
  bool surface_patches{true};       ///< grow over surface patches cut at concave folds (else over pixels)
  int patch_px{12};                 ///< side of the patches' cells, pixels, in [2, 64]
  double patch_colour_step{100.0};   ///< largest distance of two neighbouring patches' mean colours (8-bit RGB), in (0, 442]
  double patch_fold_deg{20.0};      ///< largest change of neighbouring patches' normals at a concave fold, degrees, in [0, 180]
  double smooth_deg{30.0};          ///< a patch's normal is fitted over it and its neighbours whose own normals are within this angle, degrees, in [0, 90]
  int patch_min_points{16};         ///< a patch with fewer points has no normal and is not grown from, in [3, 4096]
  double isolated_extent_m{0.25};   ///< a positive click's depth-connected part off the plane is in the mask when its points' box diagonal is at most this and it holds no negative click (0: off), metres, in [0, 10]
  bool colour_fallback{true};       ///< frames without depth: grow by colour (else `no_valid_depth`)
  int colour_cut_iterations{3};     ///< step 5, the colour graph cut's iterations (0: off), in [0, 64]
  double colour_cut_margin{0.25};   ///< step 5's band around the grown mask's bounding box, times its longer side (plus 10 px), in [0, 4]
  int colour_cut_core_px{4};        ///< step 5: grown-mask pixels this far inside it (Chebyshev) are certain, in [0, 64]
  int colour_cut_click_px{5};       ///< step 5: the discs of this radius around the clicks are certain, in [0, 64]
  double colour_cut_context{0.5};   ///< step 5's colour models also read a ring around the band, this times the band's margin (1000: the whole image), in [0, 1000]
  double colour_cut_smoothness{50.0};  ///< step 5's pair weight (`colour_cut_options::smoothness`), in (0, 10000]
  int roi_margin_px{128};           ///< first window: the clicks' bounding box and this margin (0: the whole box / image), in [0, 32768]
  std::size_t max_clicks{256};      ///< more clicks are `core_errc::too_large`, in [1, 65535]
  std::size_t max_pixels{std::size_t{1} << 25};  ///< larger images are `core_errc::too_large`, >= 1

  /// @brief Nothing, or `perception_errc::invalid_settings` naming the first field outside its domain.
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = perception_errc::invalid_settings;
    if (connectivity != 4 && connectivity != 8)
      return setting_error(code, "region_grow_options::connectivity", "must be 4 or 8", connectivity);
    if (!(depth_jump_rel > 0.0 && depth_jump_rel <= 1.0))
      return setting_error(code, "region_grow_options::depth_jump_rel", "must be in (0, 1]", depth_jump_rel);
    if (normal_radius_px < 1 || normal_radius_px > 32)
      return setting_error(code, "region_grow_options::normal_radius_px", "must be in [1, 32]", normal_radius_px);
    if (!(fold_deg >= 0.0 && fold_deg <= 180.0))
      return setting_error(code, "region_grow_options::fold_deg", "must be in [0, 180]", fold_deg);
    if (!(convex_deg >= fold_deg && convex_deg <= 180.0))
      return setting_error(code, "region_grow_options::convex_deg", "must be in [fold_deg, 180]", convex_deg);
    if (colour_radius_px < 0 || colour_radius_px > 16)
      return setting_error(code, "region_grow_options::colour_radius_px", "must be in [0, 16]", colour_radius_px);
    if (!(colour_step > 0.0 && colour_step <= 442.0))
      return setting_error(code, "region_grow_options::colour_step", "must be in (0, 442]", colour_step);
    if (!(colour_from_click > 0.0 && colour_from_click <= 442.0))
      return setting_error(code, "region_grow_options::colour_from_click", "must be in (0, 442]", colour_from_click);
    if (!(colour_only_from_click > 0.0 && colour_only_from_click <= 442.0))
      return setting_error(code, "region_grow_options::colour_only_from_click", "must be in (0, 442]",
                           colour_only_from_click);
    if (invalid_hops < 0 || invalid_hops > 64)
      return setting_error(code, "region_grow_options::invalid_hops", "must be in [0, 64]", invalid_hops);
    if (click_search_px < 0 || click_search_px > 64)
      return setting_error(code, "region_grow_options::click_search_px", "must be in [0, 64]", click_search_px);
    if (!(plane_band_m > 0.0 && plane_band_m <= 1.0))
      return setting_error(code, "region_grow_options::plane_band_m", "must be in (0, 1]", plane_band_m);
    if (!(plane_normal_deg > 0.0 && plane_normal_deg <= 90.0))
      return setting_error(code, "region_grow_options::plane_normal_deg", "must be in (0, 90]", plane_normal_deg);
    if (!(plane_min_fraction > 0.0 && plane_min_fraction <= 1.0))
      return setting_error(code, "region_grow_options::plane_min_fraction", "must be in (0, 1]", plane_min_fraction);
    if (plane_iterations < 1 || plane_iterations > 100000)
      return setting_error(code, "region_grow_options::plane_iterations", "must be in [1, 100000]", plane_iterations);
    if (plane_sample_stride_px < 1 || plane_sample_stride_px > 64)
      return setting_error(code, "region_grow_options::plane_sample_stride_px", "must be in [1, 64]",
                           plane_sample_stride_px);
    if (patch_px < 2 || patch_px > 64)
      return setting_error(code, "region_grow_options::patch_px", "must be in [2, 64]", patch_px);
    if (!(patch_colour_step > 0.0 && patch_colour_step <= 442.0))
      return setting_error(code, "region_grow_options::patch_colour_step", "must be in (0, 442]", patch_colour_step);
    if (!(patch_fold_deg >= 0.0 && patch_fold_deg <= 180.0))
      return setting_error(code, "region_grow_options::patch_fold_deg", "must be in [0, 180]", patch_fold_deg);
    if (!(smooth_deg >= 0.0 && smooth_deg <= 90.0))
      return setting_error(code, "region_grow_options::smooth_deg", "must be in [0, 90]", smooth_deg);
    if (patch_min_points < 3 || patch_min_points > 4096)
      return setting_error(code, "region_grow_options::patch_min_points", "must be in [3, 4096]", patch_min_points);
    if (!(isolated_extent_m >= 0.0 && isolated_extent_m <= 10.0))
      return setting_error(code, "region_grow_options::isolated_extent_m", "must be in [0, 10]", isolated_extent_m);
    if (colour_cut_iterations < 0 || colour_cut_iterations > 64)
      return setting_error(code, "region_grow_options::colour_cut_iterations", "must be in [0, 64]", colour_cut_iterations);
    if (!(colour_cut_margin >= 0.0 && colour_cut_margin <= 4.0))
      return setting_error(code, "region_grow_options::colour_cut_margin", "must be in [0, 4]", colour_cut_margin);
    if (colour_cut_core_px < 0 || colour_cut_core_px > 64)
      return setting_error(code, "region_grow_options::colour_cut_core_px", "must be in [0, 64]", colour_cut_core_px);
    if (colour_cut_click_px < 0 || colour_cut_click_px > 64)
      return setting_error(code, "region_grow_options::colour_cut_click_px", "must be in [0, 64]", colour_cut_click_px);
    if (!(colour_cut_context >= 0.0 && colour_cut_context <= 1000.0))
      return setting_error(code, "region_grow_options::colour_cut_context", "must be in [0, 1000]", colour_cut_context);
    if (!(colour_cut_smoothness > 0.0 && colour_cut_smoothness <= 10000.0))
      return setting_error(code, "region_grow_options::colour_cut_smoothness", "must be in (0, 10000]",
                           colour_cut_smoothness);
    if (roi_margin_px < 0 || roi_margin_px > 32768)
      return setting_error(code, "region_grow_options::roi_margin_px", "must be in [0, 32768]", roi_margin_px);
    if (max_clicks < 1 || max_clicks > 65535)
      return setting_error(code, "region_grow_options::max_clicks", "must be in [1, 65535]", max_clicks);
    if (max_pixels < 1) return setting_error(code, "region_grow_options::max_pixels", "must be >= 1", max_pixels);
    return {};
  }
};

/// @brief A plane `n . p + d = 0` in the camera frame (`n` unit, facing the camera).
struct region_plane {
  Eigen::Vector3f n{0.0f, 0.0f, -1.0f};
  float d{0.0f};
  std::size_t inliers{0};  ///< RANSAC samples within the band after the refit
  std::size_t samples{0};  ///< samples considered
};

/// @brief Why a step between two neighbouring pixels was refused (see the file doc, step 3).
enum class grow_cut : std::uint8_t {
  none,     ///< taken
  outside,  ///< outside the box
  depth,    ///< a depth jump
  fold,     ///< a concave fold (or a convex one sharper than `convex_deg`)
  plane,    ///< a plane pixel
  colour,   ///< a colour edge (or, colour-only, too far from the click's colour)
  invalid,  ///< no depth, and more than `invalid_hops` steps or a colour edge
  claimed,  ///< held by another click's region
};
inline constexpr std::size_t grow_cut_count = 8;

/// @brief What step 5 (the colour cut) did.
enum class colour_cut_status : std::uint8_t {
  off,            ///< `colour_cut_iterations` is 0
  applied,        ///< the mask is the cut's
  no_background,  ///< skipped, the grown mask stays: it covers the whole image, nothing is background
  too_large,      ///< skipped, the grown mask stays: more probable pixels than `colour_cut_options::max_nodes`
};

[[nodiscard]] constexpr std::string_view to_string(colour_cut_status s) noexcept {
  switch (s) {
    case colour_cut_status::off: return "off";
    case colour_cut_status::applied: return "applied";
    case colour_cut_status::no_background: return "no_background";
    case colour_cut_status::too_large: return "too_large";
  }
  return "unknown";
}

/// @brief The prediction with what shaped it.
struct region_grow_result {
  gvla::scored_mask mask;
  std::optional<region_plane> plane;               ///< the plane removed, if any
  std::size_t plane_pixels{0};                     ///< pixels of the last window classified as the plane
  std::array<std::size_t, grow_cut_count> cuts{};  ///< refused steps of the positive regions, by `grow_cut`
  bool geometric{false};                           ///< grown over depth (false: colour only)
  colour_cut_status colour_cut{colour_cut_status::off};  ///< step 5
};

namespace detail {

/// Zero of a scalar or a fixed-size Eigen vector (`T{}` leaves Eigen's coefficients unset).
template <class T>
[[nodiscard]] T zero_of() noexcept {
  if constexpr (std::is_arithmetic_v<T>)
    return T(0);
  else
    return T::Zero();
}

/// Separable box sum of `src` (W x H) over a (2r+1)^2 window, clipped at the borders.
template <class T>
void box_sum(const std::vector<T>& src, std::vector<T>& dst, std::vector<T>& tmp, int W, int H, int r) {
  tmp.resize(src.size());
  dst.resize(src.size());
  for (int y = 0; y < H; ++y) {
    const T* s = src.data() + static_cast<std::size_t>(y) * W;
    T* t = tmp.data() + static_cast<std::size_t>(y) * W;
    T acc = zero_of<T>();
    for (int x = 0; x < std::min(r, W); ++x) acc += s[x];
    for (int x = 0; x < W; ++x) {
      if (x + r < W) acc += s[x + r];
      if (x - r - 1 >= 0) acc -= s[x - r - 1];
      t[x] = acc;
    }
  }
  // Vertical pass row by row (a running sum per column), so memory is read in order.
  std::vector<T> acc(static_cast<std::size_t>(W), zero_of<T>());
  const auto add_row = [&](int y, float sign) {
    const T* t = tmp.data() + static_cast<std::size_t>(y) * W;
    for (int x = 0; x < W; ++x) acc[static_cast<std::size_t>(x)] += sign * t[x];
  };
  for (int y = 0; y < std::min(r, H); ++y) add_row(y, 1.0f);
  for (int y = 0; y < H; ++y) {
    if (y + r < H) add_row(y + r, 1.0f);
    if (y - r - 1 >= 0) add_row(y - r - 1, -1.0f);
    std::copy(acc.begin(), acc.end(), dst.begin() + static_cast<std::ptrdiff_t>(y) * W);
  }
}

/// `perception_errc::bad_feedback` when a positive and a negative click fall on the same
/// pixel (`round_half_up` of each coordinate; clicks already checked to be on the image of
/// width `W`): the prompt says both "this pixel is the object" and "it is not". Index = the
/// later of the two clicks.
[[nodiscard]] inline result<void> check_no_contradiction(std::span<const click> clicks, int W) {
  std::vector<std::pair<std::uint64_t, std::size_t>> keyed;  // (pixel, click)
  keyed.reserve(clicks.size());
  for (std::size_t i = 0; i < clicks.size(); ++i) {
    const auto x = static_cast<std::uint64_t>(round_half_up(clicks[i].px.x()));
    const auto y = static_cast<std::uint64_t>(round_half_up(clicks[i].px.y()));
    keyed.emplace_back(y * static_cast<std::uint64_t>(W) + x, i);
  }
  std::sort(keyed.begin(), keyed.end());
  for (std::size_t a = 0; a < keyed.size();) {
    std::size_t b = a;
    std::optional<std::size_t> pos, neg;
    for (; b < keyed.size() && keyed[b].first == keyed[a].first; ++b) {
      const std::size_t i = keyed[b].second;  // ascending within one pixel
      (clicks[i].positive ? pos : neg) = i;
    }
    if (pos && neg) {
      const Eigen::Vector2d& p = clicks[*pos].px;
      return make_error(perception_errc::bad_feedback,
                        "a positive and a negative click on the same pixel (" +
                            std::to_string(static_cast<long long>(round_half_up(p.x()))) + ", " +
                            std::to_string(static_cast<long long>(round_half_up(p.y()))) + ")",
                        std::nullopt, std::max(*pos, *neg));
    }
    a = b;
  }
  return {};
}

}  // namespace detail

/// @brief The embedded weight-free `mask_predictor` (see the file doc). A baseline.
class region_grow_predictor {
 public:
  region_grow_options options{};

  /// @brief One mask grown from the prompt's clicks (see the file doc for the steps,
  /// the score and the errors).
  [[nodiscard]] result<std::vector<gvla::scored_mask>> predict(const mask_frame& f, const mask_prompt& q) const {
    auto r = predict_region(f, q);
    if (!r) return forward_error(std::move(r.error()));
    std::vector<gvla::scored_mask> masks;
    masks.push_back(std::move(r->mask));
    return masks;
  }

  /// @brief `predict` with the plane and the refused steps by cause (for diagnostics).
  [[nodiscard]] result<region_grow_result> predict_region(const mask_frame& f, const mask_prompt& q) const {
    if (auto ok = options.validate(); !ok) return forward_error(ok.error());
    const int W = f.rgb.width(), H = f.rgb.height();
    if (f.rgb.empty()) return make_error(core_errc::empty_input, "the colour image is empty");
    if (W > max_image_side || H > max_image_side)
      return make_error(core_errc::too_large, "image side larger than gvla::max_image_side");
    const std::size_t n = static_cast<std::size_t>(W) * static_cast<std::size_t>(H);
    if (n > options.max_pixels)
      return make_error(core_errc::too_large, "the image has " + std::to_string(n) +
                                                  " pixels, more than region_grow_options::max_pixels");
    const bool depth_given = !f.depth_m.empty();
    if (depth_given) {
      if (auto ok = check_same_shape(f.depth_m, f.rgb, "depth and colour"); !ok) return forward_error(ok.error());
    }
    if (f.has_depth() && !(std::isfinite(f.cam->intrinsics.fx) && f.cam->intrinsics.fx > 0.0 &&
                           std::isfinite(f.cam->intrinsics.fy) && f.cam->intrinsics.fy > 0.0 &&
                           std::isfinite(f.cam->intrinsics.cx) && std::isfinite(f.cam->intrinsics.cy)))
      return make_error(core_errc::invalid_argument, "the camera's intrinsics are not finite and positive");
    if (f.has_depth() && (f.cam->intrinsics.width != W || f.cam->intrinsics.height != H))
      return make_error(core_errc::shape_mismatch, "the camera is " + std::to_string(f.cam->intrinsics.width) + "x" +
                                                       std::to_string(f.cam->intrinsics.height) + " but the image is " +
                                                       std::to_string(W) + "x" + std::to_string(H));
    if (!q.previous.empty()) {
      if (auto ok = check_same_shape(q.previous, f.rgb, "previous mask and colour"); !ok) return forward_error(ok.error());
    }
    if (q.clicks.size() > options.max_clicks)
      return make_error(core_errc::too_large, std::to_string(q.clicks.size()) +
                                                  " clicks, more than region_grow_options::max_clicks");
    for (std::size_t i = 0; i < q.clicks.size(); ++i) {
      const Eigen::Vector2d& p = q.clicks[i].px;
      if (!p.allFinite() || p.x() < -0.5 || p.y() < -0.5 || p.x() >= W - 0.5 || p.y() >= H - 0.5)
        return make_error(perception_errc::bad_feedback, "click outside the image or not finite", std::nullopt, i);
    }
    if (std::none_of(q.clicks.begin(), q.clicks.end(), [](const click& c) { return c.positive; }))
      return make_error(perception_errc::bad_feedback, "the prompt has no positive click");
    if (auto ok = detail::check_no_contradiction(q.clicks, W); !ok) return forward_error(ok.error());
    if (q.box) {
      const pixel_box& b = *q.box;
      if (b.x0 < 0 || b.y0 < 0 || b.x1 > W || b.y1 > H || b.x0 >= b.x1 || b.y0 >= b.y1)
        return make_error(core_errc::out_of_range, "the box [" + std::to_string(b.x0) + ", " + std::to_string(b.x1) +
                                                       ") x [" + std::to_string(b.y0) + ", " + std::to_string(b.y1) +
                                                       ") is empty or not inside the image");
    }
    const bool geometric = f.has_depth();
    if (!geometric && !options.colour_fallback)
      return make_error(core_errc::no_valid_depth,
                        "the frame has no depth (or no camera) and region_grow_options::colour_fallback is off");

    if (geometric) {
      bool any = false;
      for (int y = 0; y < H && !any; ++y) {
        const float* row = f.depth_m.row(y);
        for (int x = 0; x < W; ++x)
          if (row[x] > 0.0f && row[x] < std::numeric_limits<float>::infinity()) {
            any = true;
            break;
          }
      }
      if (!any) return make_error(core_errc::no_valid_depth, "the frame has no valid depth pixel");
    }
    const pixel_box B = q.box.value_or(pixel_box{0, 0, W, H});
    // The clicks' pixels; positive ones must lie in the box, negative ones outside it do nothing.
    std::vector<std::pair<pixel, bool>> at;
    int cx0 = W, cy0 = H, cx1 = -1, cy1 = -1;
    for (std::size_t i = 0; i < q.clicks.size(); ++i) {
      const click& c = q.clicks[i];
      const int x = std::clamp(static_cast<int>(round_half_up(c.px.x())), 0, W - 1);
      const int y = std::clamp(static_cast<int>(round_half_up(c.px.y())), 0, H - 1);
      const bool in_box = x >= B.x0 && x < B.x1 && y >= B.y0 && y < B.y1;
      if (c.positive && !in_box)
        return make_error(perception_errc::bad_feedback, "a positive click outside the box", std::nullopt, i);
      at.emplace_back(pixel{x, y}, c.positive);
      if (!in_box) continue;
      cx0 = std::min(cx0, x);
      cy0 = std::min(cy0, y);
      cx1 = std::max(cx1, x);
      cy1 = std::max(cy1, y);
    }
    region_grow_result res;
    res.geometric = geometric;
    if (geometric && options.remove_plane) res.plane = global_plane(f);
    // Grow in a window around the clicks; a region that reaches the window's edge (not the
    // box's) is grown again in a window twice the margin, up to the box.
    int margin = options.roi_margin_px;
    work w;  // reused by the wider windows: their buffers are allocated once
    for (;;) {
      pixel_box roi = B;
      if (margin > 0) {
        roi = pixel_box{std::max(B.x0, cx0 - margin), std::max(B.y0, cy0 - margin), std::min(B.x1, cx1 + 1 + margin),
                        std::min(B.y1, cy1 + 1 + margin)};
      }
      auto touches = grow_window(f, roi, B, at, w, res);
      if (!touches) return forward_error(std::move(touches.error()));
      if (!*touches || roi == B) break;
      margin = margin > (1 << 14) ? (1 << 15) : 2 * margin;
    }
    if (options.colour_cut_iterations > 0) colour_refine(f, B, at, w, res);
    return res;
  }

  /// @brief The supporting plane the predictor would remove from a frame with depth, for
  /// inspection; `std::nullopt` when there is none (or `remove_plane` is off or no depth).
  [[nodiscard]] result<std::optional<region_plane>> plane_of(const mask_frame& f) const {
    if (auto ok = options.validate(); !ok) return forward_error(ok.error());
    if (!f.has_depth() || !options.remove_plane) return std::optional<region_plane>{};
    if (auto ok = check_same_shape(f.depth_m, f.rgb, "depth and colour"); !ok) return forward_error(ok.error());
    if (f.cam->intrinsics.width != f.rgb.width() || f.cam->intrinsics.height != f.rgb.height())
      return make_error(core_errc::shape_mismatch, "the camera's size is not the image's");
    bool any = false;
    for (int y = 0; y < f.depth_m.height() && !any; ++y)
      for (int x = 0; x < f.depth_m.width(); ++x)
        if (f.depth_m(x, y) > 0.0f && f.depth_m(x, y) < std::numeric_limits<float>::infinity()) {
          any = true;
          break;
        }
    if (!any) return make_error(core_errc::no_valid_depth, "the frame has no valid depth pixel");
    return global_plane(f);
  }

 private:
  struct seed {
    std::int32_t pixel{0};
    bool positive{true};
    bool on_plane{false};
    Eigen::Vector3f colour{0, 0, 0};
  };

  /// One surface patch (see the file doc, step 3 with `surface_patches`).
  struct patch {
    Eigen::Vector3f c{0, 0, 0};  // centroid
    Eigen::Vector3f n{0, 0, 0};  // unit normal facing the camera (zero: too few points)
    Eigen::Vector3f colour{0, 0, 0};  // mean colour
    std::int32_t count{0};
    Eigen::Vector3d s1{Eigen::Vector3d::Zero()};  // sum of the points
    Eigen::Matrix3d s2{Eigen::Matrix3d::Zero()};  // sum of their outer products
  };

  struct work {
    int ox{0}, oy{0};  // the window's origin in the frame
    int W{0}, H{0};    // the window's size
    bool geometric{false};
    bool patch_mode{false};  // grown over surface patches (step 3), not pixels (3')
    pixel_box box{};
    std::vector<Eigen::Vector3f> col;  // box-filtered colour
    std::vector<Eigen::Vector3f> P;    // camera-frame points (z = 0: invalid)
    std::vector<Eigen::Vector3f> N;    // unit normals facing the camera (zero: unknown)
    std::vector<std::uint8_t> plane;   // 1 = plane pixel
    std::vector<std::uint16_t> owner;  // 0 = unclaimed, else seed index + 1
    std::vector<std::uint8_t> seed_positive;  // per seed of the last window
    std::vector<Eigen::Vector3f> a, b, c, d, tmp;  // scratch of the filters
    std::vector<std::uint8_t> hops;     // steps taken through pixels without depth
    std::vector<std::int32_t> anchors;  // for those: the last pixel with depth before them
    std::vector<std::int32_t> queue;
    std::vector<std::int32_t> pid;  // patch of each pixel (-1: none)
    std::vector<patch> patches;  // surface patches (step 3)
    std::vector<std::int32_t> adj_start, adj;  // patch adjacency (CSR)
    bool isolated_cut{false};  // a click's part may be isolated but reaches an open edge of the window
    float patch_colour2{0.0f}, cos_patch_fold{1.0f}, cos_fold{1.0f}, cos_convex{1.0f}, colour_step2{0.0f}, colour_click2{0.0f};
  };

  [[nodiscard]] static std::int32_t idx(const work& w, int x, int y) noexcept { return y * w.W + x; }
  [[nodiscard]] static bool valid(const work& w, std::int32_t i) noexcept {
    return !w.geometric || w.P[static_cast<std::size_t>(i)].z() > 0.0f;
  }

  /// Grows the clicks' regions in the window `roi` (inside the box `B`) into `res`.
  /// @return whether the mask reaches an edge of the window that is not an edge of `B`.
  [[nodiscard]] result<bool> grow_window(const mask_frame& f, const pixel_box& roi, const pixel_box& B,
                                         const std::vector<std::pair<pixel, bool>>& at, work& w,
                                         region_grow_result& res) const {
    w.plane.clear();
    w.ox = roi.x0;
    w.oy = roi.y0;
    w.W = roi.x1 - roi.x0;
    w.H = roi.y1 - roi.y0;
    w.geometric = res.geometric;
    w.box = pixel_box{B.x0 - w.ox, B.y0 - w.oy, B.x1 - w.ox, B.y1 - w.oy};
    w.cos_fold = static_cast<float>(std::cos(options.fold_deg * std::numbers::pi / 180.0));
    w.cos_convex = static_cast<float>(std::cos(options.convex_deg * std::numbers::pi / 180.0));
    w.colour_step2 = static_cast<float>(options.colour_step * options.colour_step);
    w.cos_patch_fold = static_cast<float>(std::cos(options.patch_fold_deg * std::numbers::pi / 180.0));
    w.patch_colour2 = static_cast<float>(options.patch_colour_step * options.patch_colour_step);
    const double from_click = w.geometric ? options.colour_from_click : options.colour_only_from_click;
    w.colour_click2 = static_cast<float>(from_click * from_click);
    prepare_colour(f.rgb.sub(w.ox, w.oy, w.W, w.H), w);
    if (w.geometric) {
      prepare_points(f, w);
      if (res.plane) classify_plane(w, *res.plane);
    }
    std::vector<seed> seeds;
    for (std::size_t i = 0; i < at.size(); ++i) {
      const int x = at[i].first.x - w.ox, y = at[i].first.y - w.oy;
      if (x < 0 || y < 0 || x >= w.W || y >= w.H) continue;  // a negative click outside the box
      std::optional<std::int32_t> p = idx(w, x, y);
      if (w.geometric) {
        p = snap(w, x, y);
        if (!p) {
          if (at[i].second)
            return make_error(core_errc::no_valid_depth,
                              "no valid depth within region_grow_options::click_search_px of the click", std::nullopt, i);
          continue;  // a negative click on a hole: nothing to grow
        }
      }
      seed s;
      s.pixel = *p;
      s.positive = at[i].second;
      s.on_plane = !w.plane.empty() && w.plane[static_cast<std::size_t>(*p)] != 0;
      s.colour = w.col[static_cast<std::size_t>(*p)];
      seeds.push_back(s);
    }
    w.seed_positive.clear();
    for (const seed& s : seeds) w.seed_positive.push_back(s.positive ? 1 : 0);
    res.cuts.fill(0);
    res.plane_pixels = 0;
    for (const std::uint8_t v : w.plane) res.plane_pixels += v;
    const bool on_plane = std::any_of(seeds.begin(), seeds.end(), [](const seed& s) { return s.on_plane; });
    w.patch_mode = w.geometric && options.surface_patches && !on_plane;
    if (w.patch_mode) {
      grow_patches(w, seeds, res.cuts);
    } else {
      if (w.geometric) prepare_normals(w);
      grow(w, seeds, res.cuts);
    }
    image<std::uint8_t> local(w.W, w.H, 0);
    for (std::size_t i = 0; i < local.storage().size(); ++i) {
      const std::uint16_t o = w.owner[i];
      if (o != 0 && seeds[o - 1u].positive) local.storage()[i] = 1;
    }
    fill_holes(w, seeds, local);
    res.mask.score = boundary_score(w, seeds, local);
    bool touches = w.patch_mode && w.isolated_cut;
    for (int x = 0; x < w.W && !touches; ++x)
      touches = (roi.y0 > B.y0 && local(x, 0)) || (roi.y1 < B.y1 && local(x, w.H - 1));
    for (int y = 0; y < w.H && !touches; ++y)
      touches = (roi.x0 > B.x0 && local(0, y)) || (roi.x1 < B.x1 && local(w.W - 1, y));
    res.mask.mask = image<std::uint8_t>(f.rgb.width(), f.rgb.height(), 0);
    for (int y = 0; y < w.H; ++y)
      std::copy_n(local.data() + static_cast<std::size_t>(y) * w.W, w.W, &res.mask.mask(w.ox, w.oy + y));
    return touches;
  }

  void prepare_colour(image_view<rgb8> rgb, work& w) const {
    const int W = w.W, H = w.H, r = options.colour_radius_px;
    std::vector<Eigen::Vector3f>& c = r == 0 ? w.col : w.a;
    c.resize(static_cast<std::size_t>(W) * H);
    for (int y = 0; y < H; ++y) {
      const rgb8* row = rgb.row(y);
      for (int x = 0; x < W; ++x) c[static_cast<std::size_t>(y) * W + x] = Eigen::Vector3f(row[x].r, row[x].g, row[x].b);
    }
    if (r == 0) return;
    detail::box_sum(c, w.col, w.tmp, W, H, r);
    // The clipped window's pixel count, to turn sums into means.
    for (int y = 0; y < H; ++y) {
      const int ny = std::min(y + r, H - 1) - std::max(y - r, 0) + 1;
      for (int x = 0; x < W; ++x) {
        const int nx = std::min(x + r, W - 1) - std::max(x - r, 0) + 1;
        w.col[static_cast<std::size_t>(y) * W + x] /= static_cast<float>(nx * ny);
      }
    }
  }

  bool prepare_points(const mask_frame& f, work& w) const {
    const pinhole& K = f.cam->intrinsics;
    const int W = w.W, H = w.H;
    w.P.assign(static_cast<std::size_t>(W) * H, Eigen::Vector3f::Zero());
    const float ifx = static_cast<float>(1.0 / K.fx), ify = static_cast<float>(1.0 / K.fy);
    // Window pixel (x, y) is frame pixel (x + ox, y + oy).
    const float cx = static_cast<float>(K.cx - w.ox), cy = static_cast<float>(K.cy - w.oy);
    std::size_t count = 0;
    for (int y = 0; y < H; ++y) {
      const float* row = f.depth_m.row(y + w.oy) + w.ox;
      const float ry = (static_cast<float>(y) - cy) * ify;
      for (int x = 0; x < W; ++x) {
        const float z = row[x];
        if (!(z > 0.0f && z < std::numeric_limits<float>::infinity())) continue;
        w.P[static_cast<std::size_t>(y) * W + x] = Eigen::Vector3f((static_cast<float>(x) - cx) * ifx * z, ry * z, z);
        ++count;
      }
    }
    return count > 0;
  }

  /// The largest 3D step between neighbours at depth z (the depth cue).
  [[nodiscard]] float jump(float z, bool diagonal) const noexcept {
    return static_cast<float>(options.depth_jump_rel) * z * (diagonal ? 1.41421356f : 1.0f);
  }

  void prepare_normals(work& w) const {
    const int W = w.W, H = w.H;
    const std::size_t n = w.P.size();
    std::vector<Eigen::Vector3f>& gx = w.a;
    std::vector<Eigen::Vector3f>& gy = w.b;
    gx.assign(n, Eigen::Vector3f::Zero());
    gy.assign(n, Eigen::Vector3f::Zero());
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const std::size_t i = static_cast<std::size_t>(y) * W + x;
        const Eigen::Vector3f& p = w.P[i];
        if (!(p.z() > 0.0f)) continue;
        const float lim = jump(p.z(), false);
        if (x + 1 < W) {
          const Eigen::Vector3f& r = w.P[i + 1];
          if (r.z() > 0.0f && (r - p).norm() <= lim) gx[i] = r - p;
        }
        if (y + 1 < H) {
          const Eigen::Vector3f& d = w.P[i + static_cast<std::size_t>(W)];
          if (d.z() > 0.0f && (d - p).norm() <= lim) gy[i] = d - p;
        }
      }
    std::vector<Eigen::Vector3f>& sx = w.c;
    std::vector<Eigen::Vector3f>& sy = w.d;
    detail::box_sum(gx, sx, w.tmp, W, H, options.normal_radius_px);
    detail::box_sum(gy, sy, w.tmp, W, H, options.normal_radius_px);
    w.N.assign(n, Eigen::Vector3f::Zero());
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3f& p = w.P[i];
      if (!(p.z() > 0.0f)) continue;
      Eigen::Vector3f c = sx[i].cross(sy[i]);
      const float len = c.norm();
      if (!(len > 0.0f) || !std::isfinite(len)) continue;
      c /= len;
      if (c.dot(p) > 0.0f) c = -c;
      w.N[i] = c;
    }
  }

  /// The dominant plane of the whole frame (see the file doc, step 2), from a grid of samples
  /// whose normals are the cross product of central differences `normal_radius_px` apart.
  [[nodiscard]] std::optional<region_plane> global_plane(const mask_frame& f) const {
    const pinhole& K = f.cam->intrinsics;
    const int W = f.rgb.width(), H = f.rgb.height(), st = options.plane_sample_stride_px, r = options.normal_radius_px;
    const auto point = [&](int x, int y) -> Eigen::Vector3f {
      const float z = f.depth_m(x, y);
      if (!(z > 0.0f && z < std::numeric_limits<float>::infinity())) return Eigen::Vector3f::Zero();
      return Eigen::Vector3f(static_cast<float>((x - K.cx) / K.fx) * z, static_cast<float>((y - K.cy) / K.fy) * z, z);
    };
    std::vector<Eigen::Vector3f> SP, SN;
    for (int y = std::max(st / 2, r); y + r < H; y += st)
      for (int x = std::max(st / 2, r); x + r < W; x += st) {
        const Eigen::Vector3f p = point(x, y);
        if (!(p.z() > 0.0f)) continue;
        const Eigen::Vector3f l = point(x - r, y), rr = point(x + r, y), u = point(x, y - r), d = point(x, y + r);
        const float lim = jump(p.z(), false) * static_cast<float>(r);
        if (!(l.z() > 0.0f && rr.z() > 0.0f && u.z() > 0.0f && d.z() > 0.0f)) continue;
        if ((l - p).norm() > lim || (rr - p).norm() > lim || (u - p).norm() > lim || (d - p).norm() > lim) continue;
        Eigen::Vector3f n = (rr - l).cross(d - u);
        const float len = n.norm();
        if (!(len > 0.0f) || !std::isfinite(len)) continue;
        n /= len;
        if (n.dot(p) > 0.0f) n = -n;
        SP.push_back(p);
        SN.push_back(n);
      }
    if (SP.size() < 3) return std::nullopt;
    const float band = static_cast<float>(options.plane_band_m);
    const float cos_n = static_cast<float>(std::cos(options.plane_normal_deg * std::numbers::pi / 180.0));
    const auto inlier = [&](std::size_t i, const Eigen::Vector3f& nrm, float d) {
      return std::abs(nrm.dot(SP[i]) + d) <= band && std::abs(nrm.dot(SN[i])) >= cos_n;
    };
    const auto count_inliers = [&](const Eigen::Vector3f& nrm, float d) {
      std::size_t c = 0;
      for (std::size_t i = 0; i < SP.size(); ++i) c += inlier(i, nrm, d) ? 1u : 0u;
      return c;
    };
    std::mt19937 rng(options.plane_seed);
    const auto pick = [&]() { return SP[static_cast<std::size_t>(rng() % SP.size())]; };
    std::size_t best = 0;
    Eigen::Vector3f best_n(0, 0, -1);
    float best_d = 0.0f;
    for (int it = 0; it < options.plane_iterations; ++it) {
      const Eigen::Vector3f a = pick(), b = pick(), c = pick();
      Eigen::Vector3f nrm = (b - a).cross(c - a);
      const float len = nrm.norm();
      if (!(len > 1e-9f)) continue;
      nrm /= len;
      const float d = -nrm.dot(a);
      const std::size_t k = count_inliers(nrm, d);
      if (k > best) {
        best = k;
        best_n = nrm;
        best_d = d;
      }
    }
    if (best < 3) return std::nullopt;
    // Least-squares refit on the inliers (twice: the refit can gain points near the band).
    for (int pass = 0; pass < 2; ++pass) {
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      std::size_t k = 0;
      for (std::size_t i = 0; i < SP.size(); ++i)
        if (inlier(i, best_n, best_d)) {
          mean += SP[i].cast<double>();
          ++k;
        }
      if (k < 3) break;
      mean /= static_cast<double>(k);
      Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
      for (std::size_t i = 0; i < SP.size(); ++i)
        if (inlier(i, best_n, best_d)) {
          const Eigen::Vector3d v = SP[i].cast<double>() - mean;
          C += v * v.transpose();
        }
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
      Eigen::Vector3d nd = es.eigenvectors().col(0);
      if (nd.dot(mean) > 0.0) nd = -nd;
      best_n = nd.cast<float>();
      best_d = static_cast<float>(-nd.dot(mean));
    }
    region_plane pm;
    pm.n = best_n;
    pm.d = best_d;
    pm.inliers = count_inliers(best_n, best_d);
    pm.samples = SP.size();
    if (static_cast<double>(pm.inliers) < options.plane_min_fraction * static_cast<double>(SP.size())) return std::nullopt;
    return pm;
  }

  /// Plane pixels of the window: within the band of the plane, or beyond it.
  void classify_plane(work& w, const region_plane& pm) const {
    const float band = static_cast<float>(options.plane_band_m);
    // Height above the plane, positive on the camera's side (n faces the camera).
    const float side = pm.d > 0.0f ? 1.0f : -1.0f;
    w.plane.assign(w.P.size(), 0);
    for (std::size_t i = 0; i < w.P.size(); ++i) {
      if (!(w.P[i].z() > 0.0f)) continue;
      if (side * (pm.n.dot(w.P[i]) + pm.d) > band) continue;
      w.plane[i] = 1;
    }
  }

  [[nodiscard]] std::optional<std::int32_t> snap(const work& w, int x, int y) const {
    if (valid(w, idx(w, x, y))) return idx(w, x, y);
    const int R = options.click_search_px;
    std::optional<std::int32_t> best;
    int best_d2 = std::numeric_limits<int>::max();
    for (int dy = -R; dy <= R; ++dy)
      for (int dx = -R; dx <= R; ++dx) {
        const int xx = x + dx, yy = y + dy, d2 = dx * dx + dy * dy;
        if (xx < 0 || yy < 0 || xx >= w.W || yy >= w.H || d2 > R * R || d2 >= best_d2) continue;
        if (!valid(w, idx(w, xx, yy))) continue;
        best = idx(w, xx, yy);
        best_d2 = d2;
      }
    return best;
  }

  /// The verdict on a step from claimed pixel p (of seed s) to its neighbour q = p + (dx, dy).
  /// `anchor` is p, or the last pixel with depth before p when p has none (`hops` steps back).
  [[nodiscard]] grow_cut step(const work& w, const seed& s, std::int32_t p, std::int32_t q, int dx, int dy,
                              std::int32_t anchor, int hops) const noexcept {
    const int qx = q % w.W, qy = q / w.W;
    if (qx < w.box.x0 || qx >= w.box.x1 || qy < w.box.y0 || qy >= w.box.y1) return grow_cut::outside;
    const auto pi = static_cast<std::size_t>(p), qi = static_cast<std::size_t>(q);
    const bool colour_ok = (w.col[qi] - w.col[pi]).squaredNorm() <= w.colour_step2 &&
                           (w.col[qi] - s.colour).squaredNorm() <= w.colour_click2;
    if (!w.geometric) return colour_ok ? grow_cut::none : grow_cut::colour;
    const Eigen::Vector3f& Q = w.P[qi];
    if (!(Q.z() > 0.0f)) return colour_ok ? grow_cut::none : grow_cut::invalid;
    if (!w.plane.empty() && w.plane[qi] && !s.on_plane) return grow_cut::plane;
    const bool diagonal = dx != 0 && dy != 0;
    const Eigen::Vector3f& A = w.P[static_cast<std::size_t>(anchor)];
    if ((Q - A).norm() > jump(A.z(), diagonal) * static_cast<float>(hops + 1)) return grow_cut::depth;
    if (anchor == p) {
      // Folds: the normals half a window before p and half a window after q (independent
      // windows, so the whole bend between them shows, and the noise of one pixel does not).
      const int h = options.normal_radius_px;
      const int ax = std::clamp(p % w.W - h * dx, 0, w.W - 1), ay = std::clamp(p / w.W - h * dy, 0, w.H - 1);
      const int bx = std::clamp(qx + h * dx, 0, w.W - 1), by = std::clamp(qy + h * dy, 0, w.H - 1);
      const auto ai = static_cast<std::size_t>(idx(w, ax, ay)), bi = static_cast<std::size_t>(idx(w, bx, by));
      const Eigen::Vector3f& na = w.N[ai];
      const Eigen::Vector3f& nb = w.N[bi];
      const Eigen::Vector3f& Pa = w.P[ai];
      const Eigen::Vector3f& Pb = w.P[bi];
      const float reach = jump(A.z(), false) * static_cast<float>(h + 1);
      if (na.squaredNorm() > 0.0f && nb.squaredNorm() > 0.0f && (Pa - A).norm() <= reach && (Pb - Q).norm() <= reach) {
        const float c = std::clamp(na.dot(nb), -1.0f, 1.0f);
        const bool convex = (nb - na).dot(Pb - Pa) > 0.0f;
        if (c < (convex ? w.cos_convex : w.cos_fold)) return grow_cut::fold;
      }
    }
    if (!colour_ok) return grow_cut::colour;
    return grow_cut::none;
  }

  void grow(work& w, const std::vector<seed>& seeds, std::array<std::size_t, grow_cut_count>& cuts) const {
    const std::size_t n = static_cast<std::size_t>(w.W) * w.H;
    w.owner.assign(n, 0);
    std::vector<std::uint8_t>& hops = w.hops;
    std::vector<std::int32_t>& anchors = w.anchors;
    if (w.geometric) {
      hops.assign(n, 0);
      anchors.assign(n, 0);
    }
    std::vector<std::int32_t>& queue = w.queue;
    queue.clear();
    for (std::size_t k = 0; k < seeds.size(); ++k) {
      const auto at = static_cast<std::size_t>(seeds[k].pixel);
      if (w.owner[at] != 0) continue;  // an earlier click holds the pixel
      w.owner[at] = static_cast<std::uint16_t>(k + 1);
      queue.push_back(seeds[k].pixel);
    }
    static constexpr std::array<int, 8> ddx{-1, 1, 0, 0, -1, 1, -1, 1}, ddy{0, 0, -1, 1, -1, -1, 1, 1};
    const int nn = options.connectivity;
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const std::int32_t p = queue[head];
      const auto pi = static_cast<std::size_t>(p);
      const std::uint16_t o = w.owner[pi];
      const seed& s = seeds[o - 1u];
      const int px = p % w.W, py = p / w.W;
      const bool p_valid = valid(w, p);
      const std::int32_t anchor = !w.geometric || p_valid ? p : anchors[pi];
      const int h = !w.geometric || p_valid ? 0 : hops[pi];
      for (int k = 0; k < nn; ++k) {
        const int dx = ddx[static_cast<std::size_t>(k)], dy = ddy[static_cast<std::size_t>(k)];
        const int qx = px + dx, qy = py + dy;
        if (qx < 0 || qy < 0 || qx >= w.W || qy >= w.H) continue;
        const std::int32_t q = idx(w, qx, qy);
        const auto qi = static_cast<std::size_t>(q);
        if (w.owner[qi] != 0) {
          if (s.positive && w.owner[qi] != o && !seeds[w.owner[qi] - 1u].positive)
            ++cuts[static_cast<std::size_t>(grow_cut::claimed)];
          continue;
        }
        const bool q_valid = valid(w, q);
        if (!q_valid && h + 1 > options.invalid_hops) {
          if (s.positive) ++cuts[static_cast<std::size_t>(grow_cut::invalid)];
          continue;
        }
        if (const auto c = step(w, s, p, q, dx, dy, anchor, h); c != grow_cut::none) {
          if (s.positive) ++cuts[static_cast<std::size_t>(c)];
          continue;
        }
        if (!q_valid) {
          hops[qi] = static_cast<std::uint8_t>(h + 1);
          anchors[qi] = anchor;
        }
        w.owner[qi] = o;
        queue.push_back(q);
      }
    }
  }

  /// The unit normal (facing the camera) of the least-squares plane of `count` points with sum
  /// `s1` and sum of outer products `s2`; zero when the points do not span a plane.
  [[nodiscard]] static Eigen::Vector3f fitted_normal(const Eigen::Vector3d& s1, const Eigen::Matrix3d& s2, double count) {
    const Eigen::Vector3d mean = s1 / count;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
    es.computeDirect(s2 / count - mean * mean.transpose());
    Eigen::Vector3d nd = es.eigenvectors().col(0);
    if (!nd.allFinite() || !(es.eigenvalues()(1) > 0.0)) return Eigen::Vector3f::Zero();
    if (nd.dot(mean) > 0.0) nd = -nd;
    return nd.normalized().cast<float>();
  }

  /// Cuts the window's valid, non-plane pixels into patches: the depth-connected parts of
  /// `patch_px`-square cells, each with its centroid and least-squares plane normal.
  void build_patches(work& w) const {
    const int W = w.W, H = w.H, S = options.patch_px;
    const std::size_t n = static_cast<std::size_t>(W) * H;
    w.pid.assign(n, -1);
    w.patches.clear();
    std::vector<std::int32_t>& stack = w.queue;
    // A cell across a colour edge (a pixel `patch_colour_step` from the patch's first pixel) is
    // split there, so that a patch's mean is not a blend of two objects' colours.
    const float split2 = w.patch_colour2;
    // Cells on the frame's grid (not the window's), so that a wider window cuts the same patches.
    for (int gy = -(w.oy % S); gy < H; gy += S)
      for (int gx = -(w.ox % S); gx < W; gx += S) {
        const int bx = std::max(gx, 0), by = std::max(gy, 0);
        const int ex = std::min(gx + S, W), ey = std::min(gy + S, H);
        for (int y0 = by; y0 < ey; ++y0)
          for (int x0 = bx; x0 < ex; ++x0) {
            const std::size_t i0 = static_cast<std::size_t>(y0) * W + x0;
            if (w.pid[i0] >= 0 || !(w.P[i0].z() > 0.0f) || (!w.plane.empty() && w.plane[i0])) continue;
            const auto id = static_cast<std::int32_t>(w.patches.size());
            Eigen::Vector3d s1 = Eigen::Vector3d::Zero();
            Eigen::Matrix3d s2 = Eigen::Matrix3d::Zero();
            Eigen::Vector3f sc = Eigen::Vector3f::Zero();
            std::int32_t count = 0;
            stack.assign(1, static_cast<std::int32_t>(i0));
            w.pid[i0] = id;
            while (!stack.empty()) {
              const std::int32_t p = stack.back();
              stack.pop_back();
              const Eigen::Vector3d v = w.P[static_cast<std::size_t>(p)].cast<double>();
              s1 += v;
              s2 += v * v.transpose();
              sc += w.col[static_cast<std::size_t>(p)];
              ++count;
              const int px = p % W, py = p / W;
              const float lim = jump(static_cast<float>(v.z()), false);
              static constexpr std::array<int, 4> ddx{-1, 1, 0, 0}, ddy{0, 0, -1, 1};
              for (std::size_t k = 0; k < 4; ++k) {
                const int qx = px + ddx[k], qy = py + ddy[k];
                if (qx < bx || qy < by || qx >= ex || qy >= ey) continue;
                const std::size_t qi = static_cast<std::size_t>(qy) * W + qx;
                if (w.pid[qi] >= 0 || !(w.P[qi].z() > 0.0f) || (!w.plane.empty() && w.plane[qi])) continue;
                if ((w.P[qi] - w.P[static_cast<std::size_t>(p)]).norm() > lim) continue;
                if ((w.col[qi] - w.col[i0]).squaredNorm() > split2) continue;
                w.pid[qi] = id;
                stack.push_back(static_cast<std::int32_t>(qi));
              }
            }
            patch pt;
            pt.count = count;
            pt.s1 = s1;
            pt.colour = sc / static_cast<float>(count);
            pt.s2 = s2;
            const Eigen::Vector3d mean = s1 / static_cast<double>(count);
            pt.c = mean.cast<float>();
            if (count >= options.patch_min_points) pt.n = fitted_normal(s1, s2, static_cast<double>(count));
            w.patches.push_back(pt);
          }
      }
    // Adjacency: patches holding a 4-neighbour pixel pair that passes the depth test.
    std::vector<std::pair<std::int32_t, std::int32_t>> edges;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const std::size_t i = static_cast<std::size_t>(y) * W + x;
        const std::int32_t a = w.pid[i];
        if (a < 0) continue;
        const float lim = jump(w.P[i].z(), false);
        const auto link = [&](std::size_t j) {
          const std::int32_t b = w.pid[j];
          if (b < 0 || b == a || (w.P[j] - w.P[i]).norm() > lim) return;
          edges.emplace_back(std::min(a, b), std::max(a, b));
        };
        if (x + 1 < W) link(i + 1);
        if (y + 1 < H) link(i + static_cast<std::size_t>(W));
      }
    std::sort(edges.begin(), edges.end());
    edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
    const std::size_t np = w.patches.size();
    w.adj_start.assign(np + 1, 0);
    for (const auto& e : edges) {
      ++w.adj_start[static_cast<std::size_t>(e.first) + 1];
      ++w.adj_start[static_cast<std::size_t>(e.second) + 1];
    }
    for (std::size_t k = 0; k < np; ++k) w.adj_start[k + 1] += w.adj_start[k];
    w.adj.assign(w.adj_start[np], 0);
    std::vector<std::int32_t> fill(w.adj_start.begin(), w.adj_start.end() - 1);
    for (const auto& e : edges) {
      w.adj[static_cast<std::size_t>(fill[static_cast<std::size_t>(e.first)]++)] = e.second;
      w.adj[static_cast<std::size_t>(fill[static_cast<std::size_t>(e.second)]++)] = e.first;
    }
    // Smoothed normals: the plane of the patch and its neighbours that lie on the same surface
    // (own normals within smooth_deg), so that a normal rests on some hundred points.
    if (options.smooth_deg > 0.0) {
      const float cos_s = static_cast<float>(std::cos(options.smooth_deg * std::numbers::pi / 180.0));
      std::vector<Eigen::Vector3f> sm(np, Eigen::Vector3f::Zero());
      for (std::size_t k = 0; k < np; ++k) {
        const patch& A = w.patches[k];
        if (A.n.squaredNorm() == 0.0f) continue;
        Eigen::Vector3d s1 = A.s1;
        Eigen::Matrix3d s2 = A.s2;
        double count = A.count;
        for (std::int32_t e = w.adj_start[k]; e < w.adj_start[k + 1]; ++e) {
          const patch& B = w.patches[static_cast<std::size_t>(w.adj[static_cast<std::size_t>(e)])];
          if (B.n.squaredNorm() == 0.0f || A.n.dot(B.n) < cos_s) continue;
          s1 += B.s1;
          s2 += B.s2;
          count += B.count;
        }
        sm[k] = fitted_normal(s1, s2, count);
      }
      for (std::size_t k = 0; k < np; ++k)
        if (sm[k].squaredNorm() > 0.0f) w.patches[k].n = sm[k];
    }
  }

  /// Whether the surface continues from patch a to its neighbour b: their (smoothed) normals
  /// within `fold_deg`, or a convex bend within `convex_deg` (LCCP's criterion).
  [[nodiscard]] grow_cut patch_step(const work& w, std::int32_t a, std::int32_t b) const noexcept {
    const patch& A = w.patches[static_cast<std::size_t>(a)];
    const patch& B = w.patches[static_cast<std::size_t>(b)];
    if ((A.colour - B.colour).squaredNorm() > w.patch_colour2) return grow_cut::colour;
    if (A.n.squaredNorm() == 0.0f || B.n.squaredNorm() == 0.0f) return grow_cut::none;
    const float c = std::clamp(A.n.dot(B.n), -1.0f, 1.0f);
    if (c >= w.cos_patch_fold) return grow_cut::none;
    const bool convex = (A.n - B.n).dot(A.c - B.c) > 0.0f;
    if (convex && c >= w.cos_convex) return grow_cut::none;
    return grow_cut::fold;
  }

  /// `grow` over the patch graph: every click claims its pixel's patch, regions take
  /// neighbouring patches breadth first; a patch too small for a normal is taken but not
  /// grown from (unless it holds a click), so boundary fragments do not bridge two surfaces.
  void grow_patches(work& w, const std::vector<seed>& seeds, std::array<std::size_t, grow_cut_count>& cuts) const {
    build_patches(w);
    const std::size_t n = static_cast<std::size_t>(w.W) * w.H;
    std::vector<std::uint16_t> powner(w.patches.size(), 0);
    std::vector<std::int32_t> queue;
    std::vector<std::uint8_t> start(w.patches.size(), 0);
    for (std::size_t k = 0; k < seeds.size(); ++k) {
      const std::int32_t p = w.pid[static_cast<std::size_t>(seeds[k].pixel)];
      if (p < 0 || powner[static_cast<std::size_t>(p)] != 0) continue;
      powner[static_cast<std::size_t>(p)] = static_cast<std::uint16_t>(k + 1);
      start[static_cast<std::size_t>(p)] = 1;
      queue.push_back(p);
    }
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const std::int32_t a = queue[head];
      const patch& A = w.patches[static_cast<std::size_t>(a)];
      if (A.n.squaredNorm() == 0.0f && !start[static_cast<std::size_t>(a)]) continue;
      const std::uint16_t o = powner[static_cast<std::size_t>(a)];
      const bool positive = seeds[o - 1u].positive;
      for (std::int32_t k = w.adj_start[static_cast<std::size_t>(a)]; k < w.adj_start[static_cast<std::size_t>(a) + 1]; ++k) {
        const std::int32_t b = w.adj[static_cast<std::size_t>(k)];
        if (powner[static_cast<std::size_t>(b)] != 0) {
          if (positive && powner[static_cast<std::size_t>(b)] != o && !seeds[powner[static_cast<std::size_t>(b)] - 1u].positive)
            ++cuts[static_cast<std::size_t>(grow_cut::claimed)];
          continue;
        }
        if (const auto c = patch_step(w, a, b); c != grow_cut::none) {
          if (positive) ++cuts[static_cast<std::size_t>(c)];
          continue;
        }
        powner[static_cast<std::size_t>(b)] = o;
        queue.push_back(b);
      }
    }
    w.isolated_cut = false;
    if (options.isolated_extent_m > 0.0) claim_isolated(w, seeds, powner);
    // The pixels of the claimed patches go to the click they are nearest to along the surface
    // (breadth first over them, from all clicks at once), so that two regions that claimed
    // touching patches part between their clicks, not at a cell's edge.
    w.owner.assign(n, 0);
    std::vector<std::int32_t>& pq = w.queue;
    pq.clear();
    for (std::size_t k = 0; k < seeds.size(); ++k) {
      const auto at = static_cast<std::size_t>(seeds[k].pixel);
      if (w.owner[at] != 0) continue;
      w.owner[at] = static_cast<std::uint16_t>(k + 1);
      pq.push_back(seeds[k].pixel);
    }
    static constexpr std::array<int, 4> ddx{-1, 1, 0, 0}, ddy{0, 0, -1, 1};
    for (std::size_t head = 0; head < pq.size(); ++head) {
      const std::int32_t p = pq[head];
      const auto pi = static_cast<std::size_t>(p);
      const int px = p % w.W, py = p / w.W;
      for (std::size_t k = 0; k < 4; ++k) {
        const int qx = px + ddx[k], qy = py + ddy[k];
        if (qx < 0 || qy < 0 || qx >= w.W || qy >= w.H) continue;
        const std::int32_t q = idx(w, qx, qy);
        const auto qi = static_cast<std::size_t>(q);
        if (w.owner[qi] != 0 || w.pid[qi] < 0 || powner[static_cast<std::size_t>(w.pid[qi])] == 0) continue;
        if (!(w.P[pi].z() > 0.0f) || (w.P[qi] - w.P[pi]).norm() > jump(w.P[pi].z(), false)) continue;
        w.owner[qi] = w.owner[pi];
        pq.push_back(q);
      }
    }
    for (std::size_t i = 0; i < n; ++i)  // claimed, but not reached over the surface
      if (w.owner[i] == 0 && w.pid[i] >= 0) w.owner[i] = powner[static_cast<std::size_t>(w.pid[i])];
  }

  /// A positive click whose depth-connected part (its patch and every patch joined to it
  /// over depth-continuous pixels, off the plane) holds no negative click's region and fits
  /// in a box of diagonal `isolated_extent_m` is an object standing apart: the whole part is
  /// in the mask, whatever its folds and colours (a box's print, a bottle's label). A part that reaches an edge of
  /// the window that is not the box's may be larger than the window shows: the window is
  /// widened (`isolated_cut`) and the test made again there.
  void claim_isolated(work& w, const std::vector<seed>& seeds, std::vector<std::uint16_t>& powner) const {
    const std::size_t np = w.patches.size(), n = static_cast<std::size_t>(w.W) * w.H;
    std::vector<std::uint8_t> in(np, 0);
    std::vector<std::int32_t> part;
    const float limit2 = static_cast<float>(options.isolated_extent_m * options.isolated_extent_m);
    // Each patch's point box and whether it reaches an open window edge, found once (one
    // pass over the window) when the first part is tested; a part's box is their union.
    std::vector<Eigen::AlignedBox3f> pbox;
    std::vector<std::uint8_t> pedge;
    const auto patch_extents = [&] {
      pbox.assign(np, Eigen::AlignedBox3f());
      pedge.assign(np, 0);
      for (std::size_t i = 0; i < n; ++i) {
        const std::int32_t q = w.pid[i];
        if (q < 0) continue;
        pbox[static_cast<std::size_t>(q)].extend(w.P[i]);
        const int x = static_cast<int>(i % static_cast<std::size_t>(w.W)), y = static_cast<int>(i / static_cast<std::size_t>(w.W));
        if ((x == 0 && w.box.x0 < 0) || (y == 0 && w.box.y0 < 0) || (x == w.W - 1 && w.box.x1 > w.W) ||
            (y == w.H - 1 && w.box.y1 > w.H))
          pedge[static_cast<std::size_t>(q)] = 1;
      }
    };
    for (std::size_t k = 0; k < seeds.size(); ++k) {
      if (!seeds[k].positive) continue;
      const std::int32_t p0 = w.pid[static_cast<std::size_t>(seeds[k].pixel)];
      const auto o = static_cast<std::uint16_t>(k + 1);
      if (p0 < 0 || powner[static_cast<std::size_t>(p0)] != o) continue;
      std::fill(in.begin(), in.end(), std::uint8_t{0});
      part.assign(1, p0);
      in[static_cast<std::size_t>(p0)] = 1;
      bool alone = true;
      for (std::size_t head = 0; head < part.size() && alone; ++head) {
        const std::int32_t a = part[head];
        for (std::int32_t e = w.adj_start[static_cast<std::size_t>(a)]; e < w.adj_start[static_cast<std::size_t>(a) + 1]; ++e) {
          const std::int32_t b = w.adj[static_cast<std::size_t>(e)];
          if (in[static_cast<std::size_t>(b)]) continue;
          const std::uint16_t ob = powner[static_cast<std::size_t>(b)];
          if (ob != 0 && !seeds[ob - 1u].positive) {
            alone = false;  // a negative click's region: the clicks part this surface
            break;
          }
          in[static_cast<std::size_t>(b)] = 1;
          part.push_back(b);
        }
      }
      if (!alone) continue;
      if (pbox.empty()) patch_extents();
      Eigen::AlignedBox3f bb;
      bool open_edge = false;
      for (const std::int32_t q : part) {
        bb.extend(pbox[static_cast<std::size_t>(q)]);
        open_edge = open_edge || pedge[static_cast<std::size_t>(q)] != 0;
      }
      if (bb.isEmpty() || bb.diagonal().squaredNorm() > limit2) continue;
      if (open_edge) {
        w.isolated_cut = true;
        continue;
      }
      for (const std::int32_t q : part)  // other positive clicks keep theirs: the mask is the union
        if (powner[static_cast<std::size_t>(q)] == 0) powner[static_cast<std::size_t>(q)] = o;
    }
  }

  /// Step 5: the colour graph cut (`colour_cut`) over a trimap made from the grown mask;
  /// keeps the cut's depth-connected parts that hold a positive click. When the cut cannot
  /// run (no pixel is background, or too many are probable) the grown mask stays and
  /// `res.colour_cut` says why.
  void colour_refine(const mask_frame& f, const pixel_box& B, const std::vector<std::pair<pixel, bool>>& at,
                     const work& w, region_grow_result& res) const {
    image<std::uint8_t>& m = res.mask.mask;
    const int W = m.width(), H = m.height();
    const std::optional<pixel_roi> mb = detail::mask_bounds(binary_mask{m.view()}, W, H);
    if (!mb) return;
    const int x0 = mb->x, y0 = mb->y, x1 = mb->x + mb->width - 1, y1 = mb->y + mb->height - 1;
    const int side = std::max(x1 - x0 + 1, y1 - y0 + 1);
    const int mg = static_cast<int>(options.colour_cut_margin * side) + 10;
    const pixel_box band{std::max(B.x0, x0 - mg), std::max(B.y0, y0 - mg), std::min(B.x1, x1 + 1 + mg),
                         std::min(B.y1, y1 + 1 + mg)};
    const std::uint8_t bgv = cut_label_value(cut_label::background), fgv = cut_label_value(cut_label::foreground);
    image<std::uint8_t> tri(W, H, bgv);
    for (int y = band.y0; y < band.y1; ++y)
      for (int x = band.x0; x < band.x1; ++x)
        tri(x, y) = cut_label_value(m(x, y) ? cut_label::probably_foreground : cut_label::probably_background);
    // The core: mask pixels whose (2r + 1)^2 square lies in the mask (an integral image
    // over the mask's bounding box; outside it nothing is set).
    if (const int r = options.colour_cut_core_px; r > 0) {
      const int bw = x1 - x0 + 1, bh = y1 - y0 + 1;
      std::vector<std::uint32_t> S(static_cast<std::size_t>(bw + 1) * static_cast<std::size_t>(bh + 1), 0);
      const auto at_s = [&](int x, int y) -> std::uint32_t& {
        return S[static_cast<std::size_t>(y) * static_cast<std::size_t>(bw + 1) + static_cast<std::size_t>(x)];
      };
      for (int y = 0; y < bh; ++y)
        for (int x = 0; x < bw; ++x)
          at_s(x + 1, y + 1) = at_s(x, y + 1) + at_s(x + 1, y) - at_s(x, y) + (m(x0 + x, y0 + y) ? 1u : 0u);
      const auto full = static_cast<std::uint32_t>((2 * r + 1) * (2 * r + 1));
      for (int y = r; y < bh - r; ++y)
        for (int x = r; x < bw - r; ++x) {
          const std::uint32_t c = at_s(x + r + 1, y + r + 1) - at_s(x - r, y + r + 1) - at_s(x + r + 1, y - r) + at_s(x - r, y - r);
          if (c == full) tri(x0 + x, y0 + y) = fgv;
        }
    }
    const int cr = options.colour_cut_click_px;
    // A click's disc, cut at the midline to the nearest click of the other kind (two close
    // clicks of both kinds share the pixels between them, neither claims the other's).
    const auto disc = [&](const pixel& c, bool positive, std::uint8_t v, const pixel_box& in) {
      for (int y = std::max(in.y0, c.y - cr); y < std::min(in.y1, c.y + cr + 1); ++y)
        for (int x = std::max(in.x0, c.x - cr); x < std::min(in.x1, c.x + cr + 1); ++x) {
          const int d2 = (x - c.x) * (x - c.x) + (y - c.y) * (y - c.y);
          if (d2 > cr * cr) continue;
          const bool nearer_other = std::any_of(at.begin(), at.end(), [&](const std::pair<pixel, bool>& o) {
            return o.second != positive && (x - o.first.x) * (x - o.first.x) + (y - o.first.y) * (y - o.first.y) <= d2;
          });
          if (!nearer_other) tri(x, y) = v;
        }
    };
    for (const auto& [c, positive] : at)
      if (positive) disc(c, true, fgv, B);
    // Negative clicks: their regions and their discs are background.
    for (int y = 0; y < w.H; ++y)
      for (int x = 0; x < w.W; ++x) {
        const std::uint16_t o = w.owner[static_cast<std::size_t>(idx(w, x, y))];
        if (o != 0 && o - 1u < w.seed_positive.size() && !w.seed_positive[o - 1u]) tri(w.ox + x, w.oy + y) = bgv;
      }
    for (const auto& [c, positive] : at)
      if (!positive) disc(c, false, bgv, pixel_box{0, 0, W, H});
    for (const auto& [c, positive] : at)
      if (positive) tri(c.x, c.y) = fgv;
    colour_cut_options copt;
    copt.iterations = options.colour_cut_iterations;
    copt.smoothness = options.colour_cut_smoothness;
    copt.max_pixels = options.max_pixels;
    // The colour models see the band and a ring `colour_cut_context` times its margin
    // around it (certain background).
    const int ring = static_cast<int>(options.colour_cut_context * mg);
    const pixel_box ctx{std::max(0, band.x0 - ring), std::max(0, band.y0 - ring), std::min(W, band.x1 + ring),
                        std::min(H, band.y1 + ring)};
    const int cw = ctx.x1 - ctx.x0, ch = ctx.y1 - ctx.y0;
    auto local = colour_cut(f.rgb.sub(ctx.x0, ctx.y0, cw, ch), tri.view().sub(ctx.x0, ctx.y0, cw, ch), copt);
    if (!local) {
      res.colour_cut =
          local.error().code == core_errc::too_large ? colour_cut_status::too_large : colour_cut_status::no_background;
      return;
    }
    res.colour_cut = colour_cut_status::applied;
    image<std::uint8_t> cutimg(W, H, 0);
    for (int y = 0; y < ch; ++y)
      std::copy_n(local->data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(cw), cw, &cutimg(ctx.x0, ctx.y0 + y));
    const image<std::uint8_t>* cut = &cutimg;
    // The parts of the cut's foreground connected to a positive click: steps to the
    // `connectivity` neighbours that pass the depth test (on frames with depth).
    const bool geo = f.has_depth();
    const pinhole K = geo ? f.cam->intrinsics : pinhole{};
    const float ifx = geo ? static_cast<float>(1.0 / K.fx) : 0.0f, ify = geo ? static_cast<float>(1.0 / K.fy) : 0.0f;
    const auto cx = static_cast<float>(K.cx), cy = static_cast<float>(K.cy);
    const auto point = [&](int x, int y) -> Eigen::Vector3f {
      const float z = f.depth_m(x, y);
      if (!(z > 0.0f && z < std::numeric_limits<float>::infinity())) return Eigen::Vector3f::Zero();
      return {(static_cast<float>(x) - cx) * ifx * z, (static_cast<float>(y) - cy) * ify * z, z};
    };
    const auto jump = static_cast<float>(options.depth_jump_rel);
    image<std::uint8_t> keep(W, H, 0);
    std::vector<std::int32_t> stack;
    // A pixel without depth is stepped through; steps from it are checked against the
    // last pixel with depth before it (its anchor).
    std::vector<std::int32_t> anchor(static_cast<std::size_t>(W) * static_cast<std::size_t>(H), -1);
    const auto push_from = [&](int x, int y, std::int32_t from) {
      keep(x, y) = 1;
      const std::int32_t i = y * W + x;
      anchor[static_cast<std::size_t>(i)] = (!geo || point(x, y).z() > 0.0f) ? i : from;
      stack.push_back(i);
    };
    const auto push = [&](int x, int y) { push_from(x, y, -1); };
    for (const auto& [c, positive] : at) {
      if (!positive) continue;
      if ((*cut)(c.x, c.y) && !keep(c.x, c.y)) push(c.x, c.y);
      if (geo && !(point(c.x, c.y).z() > 0.0f)) {  // a click on a hole starts from its disc
        for (int y = std::max(0, c.y - cr); y < std::min(H, c.y + cr + 1); ++y)
          for (int x = std::max(0, c.x - cr); x < std::min(W, c.x + cr + 1); ++x)
            if ((*cut)(x, y) && !keep(x, y) && point(x, y).z() > 0.0f) push(x, y);
      }
      while (!stack.empty()) {
        const std::int32_t p = stack.back();
        stack.pop_back();
        const int px = p % W, py = p / W;
        const std::int32_t a = anchor[static_cast<std::size_t>(p)];
        const Eigen::Vector3f P = (geo && a >= 0) ? point(a % W, a / W) : Eigen::Vector3f::Zero();
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            if (dx != 0 && dy != 0 && options.connectivity == 4) continue;
            const int u = px + dx, v = py + dy;
            if (u < 0 || v < 0 || u >= W || v >= H || keep(u, v) || !(*cut)(u, v)) continue;
            if (geo) {
              const Eigen::Vector3f Q = point(u, v);
              if (Q.z() > 0.0f && P.z() > 0.0f) {
                const int ax = a % W, ay = a / W;
                const float steps = static_cast<float>(std::max(std::abs(u - ax), std::abs(v - ay)));
                const float lim = jump * P.z() * ((dx != 0 && dy != 0) ? 1.41421356f : 1.0f) * steps;
                if ((Q - P).squaredNorm() > lim * lim) continue;
              }
            }
            push_from(u, v, a);
          }
      }
    }
    m = std::move(keep);
  }

  void fill_holes(const work& w, const std::vector<seed>& seeds, image<std::uint8_t>& mask) const {
    const int W = w.W, H = w.H;
    const std::optional<pixel_roi> mb = detail::mask_bounds(binary_mask{mask.view()}, W, H);
    if (!mb) return;
    const int x0 = mb->x, y0 = mb->y, x1 = mb->x + mb->width - 1, y1 = mb->y + mb->height - 1;
    // Flood the complement from the bounding box's border; what it does not reach is enclosed.
    const int bw = x1 - x0 + 1, bh = y1 - y0 + 1;
    std::vector<std::uint8_t> outside(static_cast<std::size_t>(bw) * bh, 0);
    std::vector<std::int32_t> stack;
    const auto push = [&](int x, int y) {
      const std::size_t i = static_cast<std::size_t>(y - y0) * bw + (x - x0);
      if (outside[i] || mask(x, y)) return;
      outside[i] = 1;
      stack.push_back(static_cast<std::int32_t>(i));
    };
    for (int x = x0; x <= x1; ++x) {
      push(x, y0);
      push(x, y1);
    }
    for (int y = y0; y <= y1; ++y) {
      push(x0, y);
      push(x1, y);
    }
    while (!stack.empty()) {
      const std::int32_t i = stack.back();
      stack.pop_back();
      const int x = x0 + i % bw, y = y0 + i / bw;
      if (x > x0) push(x - 1, y);
      if (x < x1) push(x + 1, y);
      if (y > y0) push(x, y - 1);
      if (y < y1) push(x, y + 1);
    }
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const std::size_t bi = static_cast<std::size_t>(y - y0) * bw + (x - x0);
        if (outside[bi] || mask(x, y)) continue;
        const std::size_t i = static_cast<std::size_t>(y) * W + x;
        if (!w.plane.empty() && w.plane[i]) continue;
        const std::uint16_t o = w.owner[i];
        if (o != 0 && !seeds[o - 1u].positive) continue;
        mask(x, y) = 1;
      }
  }

  [[nodiscard]] double boundary_score(const work& w, const std::vector<seed>& seeds,
                                      const image<std::uint8_t>& mask) const {
    std::size_t strong = 0, total = 0;
    const int W = w.W, H = w.H;
    static constexpr std::array<int, 4> ddx{-1, 1, 0, 0}, ddy{0, 0, -1, 1};
    seed any;
    for (const seed& s : seeds)
      if (s.positive) {
        any = s;
        break;
      }
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        if (!mask(x, y)) continue;
        for (std::size_t k = 0; k < 4; ++k) {
          const int qx = x + ddx[k], qy = y + ddy[k];
          if (qx < 0 || qy < 0 || qx >= W || qy >= H || mask(qx, qy)) continue;
          ++total;
          const std::int32_t p = idx(w, x, y), q = idx(w, qx, qy);
          const std::uint16_t o = w.owner[static_cast<std::size_t>(q)];
          if (o != 0 && !seeds[o - 1u].positive) {
            ++strong;
            continue;
          }
          if (w.patch_mode) {
            // The step's depth and plane tests, and the fold between the two pixels' patches.
            const auto pi = static_cast<std::size_t>(p), qi = static_cast<std::size_t>(q);
            if (!valid(w, p) || !valid(w, q)) continue;
            if ((!w.plane.empty() && w.plane[qi]) || (w.P[qi] - w.P[pi]).norm() > jump(w.P[pi].z(), false) ||
                (w.pid[pi] >= 0 && w.pid[qi] >= 0 && patch_step(w, w.pid[pi], w.pid[qi]) == grow_cut::fold))
              ++strong;
            continue;
          }
          const auto cut = step(w, any, p, q, qx - x, qy - y, valid(w, p) ? p : q, 0);
          if (cut == grow_cut::depth || cut == grow_cut::fold || cut == grow_cut::plane) ++strong;
        }
      }
    return total == 0 ? 1.0 : static_cast<double>(strong) / static_cast<double>(total);
  }
};

static_assert(mask_predictor<region_grow_predictor>, "region_grow_predictor must model gvla::mask_predictor");

}  // namespace gvla
