// SPDX-License-Identifier: Apache-2.0
// Compile-only tests of the FCL-backed plug-ins (gvla::collision): the grasp filter's
// obstacle hook and the path validator's swept-segment check accept them, and the
// validator's segment-check constraint rejects near misses.
#include "gvla/collision/grasp_obstacles.hpp"
#include "gvla/collision/swept.hpp"
#include "gvla/planning/validator.hpp"

#include <Eigen/Core>

#include <concepts>
#include <string>
#include <type_traits>
#include <vector>

namespace {

using gvla::path_validator;
using gvla::result;
using gvla::unit_path;

static_assert(gvla::grasp_obstacle_check<gvla::fcl_obstacle_check>);
static_assert(std::is_nothrow_invocable_r_v<bool, const gvla::fcl_obstacle_check&, const gvla::grasp_candidate&>);

template <class Check>
concept validator_accepts =
    requires(const path_validator<std::vector<Eigen::Vector3f>>& v, const unit_path& p, const Check& c) {
  { v.validate(p, c) } -> std::same_as<gvla::path_validation>;
};

struct plain_bool_check {  // bool converts to result<bool>: accepted
  bool operator()(const Eigen::Vector3d&, const Eigen::Vector3d&) const { return true; }
};
struct non_const_segment_check {
  result<bool> operator()(const Eigen::Vector3d&, const Eigen::Vector3d&) { return true; }
};
struct one_point_check {
  result<bool> operator()(const Eigen::Vector3d&) const { return true; }
};
struct string_check {  // a text verdict does not convert to result<bool>
  std::string operator()(const Eigen::Vector3d&, const Eigen::Vector3d&) const { return "free"; }
};

static_assert(validator_accepts<gvla::swept_checker>);
static_assert(validator_accepts<plain_bool_check>);
static_assert(!validator_accepts<non_const_segment_check>);
static_assert(!validator_accepts<one_point_check>);
static_assert(!validator_accepts<string_check>);

}  // namespace
