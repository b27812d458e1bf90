// SPDX-License-Identifier: Apache-2.0
// A real refiner given to a pipeline whose segmenter takes no clicks is a compile error
// (it would otherwise be dropped silently).
// expect: a point refiner needs an interactive segmenter
#include "gvla/backends/template_llm.hpp"
#include "gvla/pipeline/pipeline.hpp"

#include <span>
#include <vector>

struct plain_segmenter {
  gvla::result<std::vector<gvla::object_mask>> segment(gvla::image_view<gvla::rgb8>, std::string_view) const { return {}; }
};

struct critic {
  gvla::result<gvla::feedback> refine(gvla::image_view<gvla::rgb8>, std::string_view, const gvla::object_mask&,
                                      std::span<const gvla::click>) const {
    return gvla::feedback{};
  }
};
static_assert(gvla::point_refiner<critic>);

int main() {
  gvla::pipeline<plain_segmenter, gvla::template_llm, gvla::antipodal_proposer, gvla::no_knowledge, critic> p;
  return static_cast<int>(p.settings.knowledge.k);
}
