// SPDX-License-Identifier: Apache-2.0
// The umbrella header compiles on its own, and the shipped defaults model their concepts.
#include "gvla/gvla.hpp"

static_assert(gvla::segmenter<gvla::color_segmenter>);
static_assert(gvla::llm_backend<gvla::template_llm>);
static_assert(gvla::grasp_proposer<gvla::antipodal_proposer>);
static_assert(gvla::knowledge_retriever<gvla::knowledge_bank<>>);
static_assert(gvla::knowledge_retriever<gvla::no_knowledge>);
static_assert(gvla::point_refiner<gvla::no_refiner>);
static_assert(gvla::mask_predictor<gvla::region_grow_predictor>);
static_assert(gvla::object_locator<gvla::fixed_locator> && gvla::object_locator<gvla::asm_text_locator>);
static_assert(gvla::object_locator<gvla::replaying_locator> && gvla::mask_predictor<gvla::replaying_predictor>);
static_assert(gvla::is_point_front_end_v<gvla::point_front_end<gvla::fixed_locator, gvla::region_grow_predictor>>);
