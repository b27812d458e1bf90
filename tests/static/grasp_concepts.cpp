// SPDX-License-Identifier: Apache-2.0
// Compile-only tests of the grasp_proposer and grasp_obstacle_check concepts: positive
// models and near misses.
#include "gvla/grasp/collision_filter.hpp"
#include "gvla/grasp/concepts.hpp"

#include <Eigen/Geometry>

#include <vector>

namespace {

using gvla::grasp_candidate;
using gvla::grasp_convention;
using gvla::grasp_query;
using gvla::result;

struct canonical_proposer {
  static constexpr grasp_convention convention = grasp_convention::canonical;
  [[nodiscard]] result<std::vector<grasp_candidate>> propose(const grasp_query&) const { return {}; }
};

struct graspnet_proposer {
  static constexpr grasp_convention convention = grasp_convention::graspnet;
  [[nodiscard]] result<std::vector<grasp_candidate>> propose(const grasp_query&) const { return {}; }
};

// Returns a type convertible to the result: still a model.
struct convertible_proposals {
  operator result<std::vector<grasp_candidate>>() const { return {}; }
};
struct converting_proposer {
  static constexpr grasp_convention convention = grasp_convention::contact_graspnet;
  convertible_proposals propose(const grasp_query&) const { return {}; }
};

// Near misses.
struct no_convention {
  result<std::vector<grasp_candidate>> propose(const grasp_query&) const { return {}; }
};
struct runtime_convention {  // not a constant expression
  static inline grasp_convention convention = grasp_convention::canonical;
  result<std::vector<grasp_candidate>> propose(const grasp_query&) const { return {}; }
};
struct wrong_convention_type {
  static constexpr const char* convention = "canonical";
  result<std::vector<grasp_candidate>> propose(const grasp_query&) const { return {}; }
};
struct non_const_propose {
  static constexpr grasp_convention convention = grasp_convention::canonical;
  result<std::vector<grasp_candidate>> propose(const grasp_query&) { return {}; }
};
// A plain vector converts to the result (a proposer that cannot fail): still a model.
struct returns_plain_vector {
  static constexpr grasp_convention convention = grasp_convention::canonical;
  std::vector<grasp_candidate> propose(const grasp_query&) const { return {}; }
};
struct returns_points {
  static constexpr grasp_convention convention = grasp_convention::canonical;
  result<std::vector<Eigen::Vector3d>> propose(const grasp_query&) const { return {}; }
};
struct takes_wrong_query {
  static constexpr grasp_convention convention = grasp_convention::canonical;
  result<std::vector<grasp_candidate>> propose(int) const { return {}; }
};
struct no_propose {
  static constexpr grasp_convention convention = grasp_convention::canonical;
};

static_assert(gvla::grasp_proposer<canonical_proposer>);
static_assert(gvla::grasp_proposer<graspnet_proposer>);
static_assert(gvla::grasp_proposer<converting_proposer>);
static_assert(!gvla::grasp_proposer<no_convention>);
static_assert(!gvla::grasp_proposer<runtime_convention>);
static_assert(!gvla::grasp_proposer<wrong_convention_type>);
static_assert(!gvla::grasp_proposer<non_const_propose>);
static_assert(gvla::grasp_proposer<returns_plain_vector>);
static_assert(!gvla::grasp_proposer<returns_points>);
static_assert(!gvla::grasp_proposer<takes_wrong_query>);
static_assert(!gvla::grasp_proposer<no_propose>);
static_assert(!gvla::grasp_proposer<int>);

}  // namespace

// The collision filter's obstacle hook (grasp_obstacle_check): models and near misses.
namespace {

struct obstacle_functor {
  bool operator()(const grasp_candidate&) const { return true; }
};
struct int_verdict {  // an int converts to bool: still a model
  int operator()(const grasp_candidate&) const { return 0; }
};
struct non_const_check {
  bool operator()(const grasp_candidate&) { return false; }
};
struct takes_pose_only {
  bool operator()(const Eigen::Isometry3d&) const { return false; }
};
struct returns_nothing {
  void operator()(const grasp_candidate&) const {}
};
struct needs_two_arguments {
  bool operator()(const grasp_candidate&, double) const { return false; }
};
auto lambda_check = [](const grasp_candidate& c) { return c.width_m > 0.05; };

static_assert(gvla::grasp_obstacle_check<gvla::no_obstacle_check>);
static_assert(gvla::grasp_obstacle_check<obstacle_functor>);
static_assert(gvla::grasp_obstacle_check<int_verdict>);
static_assert(gvla::grasp_obstacle_check<decltype(lambda_check)>);
static_assert(gvla::grasp_obstacle_check<bool (*)(const grasp_candidate&)>);
static_assert(!gvla::grasp_obstacle_check<non_const_check>);
static_assert(!gvla::grasp_obstacle_check<takes_pose_only>);
static_assert(!gvla::grasp_obstacle_check<returns_nothing>);
static_assert(!gvla::grasp_obstacle_check<needs_two_arguments>);
static_assert(!gvla::grasp_obstacle_check<int>);

}  // namespace
