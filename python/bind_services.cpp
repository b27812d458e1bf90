// SPDX-License-Identifier: Apache-2.0
/// @file
/// @brief The `gvla` module's the knowledge bank and the HTTP clients.

#include "module_util.hpp"

namespace gvla::python {

void bind_services(py::module_& m) { (void)m; }

}  // namespace gvla::python
