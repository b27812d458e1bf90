// SPDX-License-Identifier: Apache-2.0
// The umbrella header compiles on its own, and the shipped defaults model their concepts.
#include "gvla/gvla.hpp"

static_assert(gvla::segmenter<gvla::color_segmenter>);
static_assert(gvla::llm_backend<gvla::template_llm>);
static_assert(gvla::grasp_proposer<gvla::antipodal_proposer>);
static_assert(gvla::knowledge_retriever<gvla::knowledge_bank<>>);
static_assert(gvla::knowledge_retriever<gvla::no_knowledge>);
static_assert(gvla::point_refiner<gvla::no_refiner>);
