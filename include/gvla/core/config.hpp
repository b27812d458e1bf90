// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief Header-only or compiled: the two ways to build with gvla.
///
/// By default every header is self-contained (header-only): include it and link the
/// target of its area. A host that rebuilds often can instead link `gvla::compiled`, a
/// static library (`src/gvla_compiled.cpp`) that compiles gvla's non-template functions,
/// and the stage templates for the default backends and both depth types, once. Its
/// targets define `GVLA_SEPARATE_COMPILATION`: the headers then declare those functions
/// without their bodies (and without the JSON machinery they need), so a host translation
/// unit parses and compiles only its own code and the templates it instantiates with its
/// own types. The results are the same in both modes.
///
/// | macro | meaning |
/// |---|---|
/// | `GVLA_SEPARATE_COMPILATION` | defined by `gvla::compiled` (and when building it) |
/// | `GVLA_BUILDING_LIBRARY` | defined only while compiling `src/gvla_compiled.cpp` |
/// | `GVLA_HEADER_BODIES` | 1 when the headers carry the bodies of the compiled functions |
/// | `GVLA_INLINE` | `inline` when header-only, nothing when compiled (one definition, in the library) |
/// | `GVLA_INSTANTIATE` | 1 when compiled: the stage templates' default instantiations are declared after them |
/// | `GVLA_EXTERN_TEMPLATE` | `extern template` in a host (the instantiation is in the library), `template` in the library |

#if defined(GVLA_SEPARATE_COMPILATION)
#define GVLA_INLINE
#define GVLA_INSTANTIATE 1
#if defined(GVLA_BUILDING_LIBRARY)
#define GVLA_HEADER_BODIES 1
#define GVLA_EXTERN_TEMPLATE template
#else
#define GVLA_HEADER_BODIES 0
#define GVLA_EXTERN_TEMPLATE extern template
#endif
#else
#define GVLA_INLINE inline
#define GVLA_HEADER_BODIES 1
#define GVLA_INSTANTIATE 0
#endif
