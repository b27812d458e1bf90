// SPDX-License-Identifier: Apache-2.0
/// @file
/// @brief The `gvla` module's frame and file readers, trajectory assembly, demonstration export and the record/replay tapes.

#include "module_util.hpp"

namespace gvla::python {

void bind_io(py::module_& m) { (void)m; }

}  // namespace gvla::python
