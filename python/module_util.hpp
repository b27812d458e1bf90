// SPDX-License-Identifier: Apache-2.0
/// @file
/// @brief What the `gvla` module's translation units share: the error translation, the
/// checks of array arguments (dtype, shape, strides, alignment; never a copy), the owning
/// array results, and the Python-facing forms of errors and chat messages. Only for the
/// module's own sources (python/*.cpp).
#pragma once

#include "gvla/core/camera.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/core/scene.hpp"
#include "gvla/knowledge/item.hpp"
#include "gvla/llm/concepts.hpp"
#include "gvla/perception/mask_predictor.hpp"
#include "gvla/trajectory/trajectory.hpp"

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <exception>
#include <initializer_list>
#include <limits>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

namespace gvla::python {

namespace py = pybind11;

// ---------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------

/// @brief A gvla `error` on its way to Python (translated to `gvla.Error` and subclasses).
struct raised_error {
  error e;
};

template <class T>
  requires(!std::is_void_v<T>)
T unwrap(result<T>&& r) {
  if (!r) throw raised_error{std::move(r.error())};
  return std::move(*r);
}

inline void unwrap(const result<void>& r) {
  if (!r) throw raised_error{r.error()};
}

/// @brief The exception classes, created once at import (they live as long as the module).
struct exception_types {
  PyObject* base{nullptr};
  std::map<std::string, PyObject*, std::less<>> by_category;
};

inline exception_types& exceptions() {
  static exception_types t;
  return t;
}

/// @brief The enumerator's name of a gvla error code (defined in gvla_module.cpp).
std::string code_name(const std::error_code& code);
/// @brief The error category of that name among the module's error enums, or null (defined in
/// gvla_module.cpp).
const std::error_category* category_named(std::string_view name);

inline void raise(const error& e) {
  const exception_types& t = exceptions();
  const std::string category = e.code.category().name();
  PyObject* type = t.base;
  if (auto it = t.by_category.find(category); it != t.by_category.end()) type = it->second;
  py::object cls = py::reinterpret_borrow<py::object>(type);
  py::object inst = cls(e.what());
  inst.attr("category") = category;
  inst.attr("code") = e.code.value();
  inst.attr("code_name") = code_name(e.code);
  inst.attr("message") = e.message;
  inst.attr("offset") = e.offset ? py::object(py::int_(*e.offset)) : py::object(py::none());
  inst.attr("index") = e.index ? py::object(py::int_(*e.index)) : py::object(py::none());
  PyErr_SetObject(type, inst.ptr());
}

// ---------------------------------------------------------------------------------------
// Arrays in
// ---------------------------------------------------------------------------------------

inline std::string type_name(const py::handle& o) { return py::str(py::type::handle_of(o).attr("__name__")); }

/// @brief A dict key as it may appear in a message: at most 64 bytes, cut at a UTF-8
/// character boundary.
inline std::string bounded_key(const std::string& k) {
  if (k.size() <= 64) return k;
  std::size_t n = 64;
  while (n > 0 && (static_cast<unsigned char>(k[n]) & 0xC0) == 0x80) --n;
  return k.substr(0, n) + "...";
}

/// @brief `o` as a dict whose keys are all in `keys` (`what` names it in messages, "unknown
/// <what> <noun> 'k'"): a misspelt key is a `ValueError` naming it and the known ones, never
/// dropped silently.
inline py::dict strict_dict(const py::handle& o, const char* what, std::span<const char* const> keys,
                            const char* noun = "key") {
  if (!py::isinstance<py::dict>(o)) throw py::type_error(std::string(what) + " must be a dict, got " + type_name(o));
  const py::dict d = py::reinterpret_borrow<py::dict>(o);
  for (const auto& kv : d) {
    const std::string k = py::str(kv.first);
    if (std::find_if(keys.begin(), keys.end(), [&k](const char* key) { return k == key; }) == keys.end()) {
      std::string known;
      for (const char* key : keys) known += (known.empty() ? "" : ", ") + std::string(key);
      throw py::value_error("unknown " + std::string(what) + " " + noun + " '" + bounded_key(k) + "' (known: " + known + ")");
    }
  }
  return d;
}

inline py::dict strict_dict(const py::handle& o, const char* what, std::initializer_list<const char*> keys,
                            const char* noun = "key") {
  return strict_dict(o, what, std::span<const char* const>(keys.begin(), keys.size()), noun);
}

// ---------------------------------------------------------------------------------------
// Scalars in
// ---------------------------------------------------------------------------------------

/// @brief An integer as a message shows it: its digits, or its length in bits when long.
inline std::string int_repr(const py::handle& v) {
  const auto bits = py::cast<std::size_t>(v.attr("bit_length")());
  return bits > 128 ? "an integer of " + std::to_string(bits) + " bits" : std::string(py::str(v));
}

/// @brief The Python integer `o` (an int or any object with `__index__`, such as
/// `numpy.int64`) as a `T` in [lo, hi]. A bool, a float or another type is a `TypeError`, a
/// value outside the range a `ValueError`, each naming `name`.
template <class T>
T int_value(const py::handle& o, std::string_view name, T lo = std::numeric_limits<T>::min(),
            T hi = std::numeric_limits<T>::max()) {
  static_assert(std::is_integral_v<T> && !std::is_same_v<T, bool>);
  if (PyBool_Check(o.ptr()) || !PyIndex_Check(o.ptr()))
    throw py::type_error(std::string(name) + " must be an int, got " + type_name(o));
  const py::object v = py::reinterpret_steal<py::object>(PyNumber_Index(o.ptr()));
  if (!v) throw py::error_already_set();
  int overflow = 0;
  const long long s = PyLong_AsLongLongAndOverflow(v.ptr(), &overflow);
  if (s == -1 && PyErr_Occurred()) throw py::error_already_set();
  unsigned long long u = 0;
  bool below = overflow < 0, above = false;
  if (overflow == 0) {
    below = std::cmp_less(s, lo);
    above = std::cmp_greater(s, hi);
  } else if (overflow > 0) {
    u = PyLong_AsUnsignedLongLong(v.ptr());
    above = PyErr_Occurred() != nullptr || std::cmp_greater(u, hi);  // an error: beyond 64 bits
    PyErr_Clear();
  }
  if (below || above) {
    const std::string range = below && hi == std::numeric_limits<T>::max()   ? ">= " + std::to_string(lo)
                              : above && lo == std::numeric_limits<T>::min() ? "<= " + std::to_string(hi)
                                  : "in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    throw py::value_error(std::string(name) + " must be " + range + ", got " + int_repr(v));
  }
  return overflow == 0 ? static_cast<T>(s) : static_cast<T>(u);
}

/// @brief The number `o` (an int, a float, or any object with `__float__` but a bool or a
/// str) as a double; another type is a `TypeError` naming `name`. No range or NaN check.
inline double number_value(const py::handle& o, std::string_view name) {
  if (PyBool_Check(o.ptr()) || py::isinstance<py::str>(o) || !py::hasattr(o, "__float__"))
    throw py::type_error(std::string(name) + " must be a number, got " + type_name(o));
  return py::float_(py::reinterpret_borrow<py::object>(o)).cast<double>();
}

/// @brief The text `o` as UTF-8: a str (one with a lone surrogate, which has no UTF-8 form,
/// is a `ValueError`), or bytes taken as they are; another type is a `TypeError`, each
/// naming `name`.
inline std::string text_value(const py::handle& o, std::string_view name) {
  if (PyBytes_Check(o.ptr())) return {PyBytes_AS_STRING(o.ptr()), static_cast<std::size_t>(PyBytes_GET_SIZE(o.ptr()))};
  if (!PyUnicode_Check(o.ptr())) throw py::type_error(std::string(name) + " must be a str, got " + type_name(o));
  Py_ssize_t n = 0;
  const char* p = PyUnicode_AsUTF8AndSize(o.ptr(), &n);
  if (p == nullptr) {
    const py::error_already_set e;  // takes the UnicodeEncodeError
    throw py::value_error(std::string(name) + " is not valid Unicode text (it has no UTF-8 form): " + e.what());
  }
  return {p, static_cast<std::size_t>(n)};
}

/// @brief `o` as a `T` for a field named `name`: integers by `int_value` (the range of `T`),
/// floating point by `number_value`, strings by `text_value`, None for an empty optional,
/// anything else by `py::cast`.
template <class T>
inline constexpr bool is_optional_v = false;
template <class T>
inline constexpr bool is_optional_v<std::optional<T>> = true;

template <class T>
T value_as(const py::handle& o, std::string_view name) {
  if constexpr (is_optional_v<T>) {
    if (o.is_none()) return std::nullopt;
    return value_as<typename T::value_type>(o, name);
  } else if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
    return int_value<T>(o, name);
  } else if constexpr (std::is_floating_point_v<T>) {
    return static_cast<T>(number_value(o, name));
  } else if constexpr (std::is_same_v<T, std::string>) {
    return text_value(o, name);
  } else {
    return py::cast<T>(o);
  }
}

/// @brief A parameter's name as a template argument, for the messages of its conversion.
template <std::size_t N>
struct param_name {
  char text[N]{};
  constexpr param_name(const char (&s)[N]) { std::copy_n(s, N, text); }  // NOLINT: implicit by design
};

/// @brief An integer parameter in [Lo, Hi], read by `int_value` (its type caster is below):
/// any Python int converts, one out of range is a `ValueError` naming `Name` and the range, a
/// bool, float or str a `TypeError`. Converts to `T`.
template <class T, param_name Name, T Lo = std::numeric_limits<T>::min(), T Hi = std::numeric_limits<T>::max()>
struct int_param {
  T value{};
  constexpr operator T() const noexcept { return value; }  // NOLINT: implicit by design
};

/// @brief A count or size (>= 0).
template <param_name Name, std::size_t Lo = 0>
using size_param = int_param<std::size_t, Name, Lo>;

/// @brief A text parameter read by `text_value` (its type caster is below): a str, as UTF-8
/// (a lone surrogate is a `ValueError` naming `Name`), or bytes as they are.
template <param_name Name>
struct text_param {
  std::string value;
  operator std::string_view() const noexcept { return value; }  // NOLINT: implicit by design
};

inline py::array as_array(const py::handle& o, const char* name) {
  if (!py::isinstance<py::array>(o))
    throw py::type_error(std::string(name) + " must be a numpy.ndarray, got " + type_name(o));
  // A masked array's mask would be ignored (its data read as if all were valid): refused.
  static const py::handle masked = py::object(py::module_::import("numpy.ma").attr("MaskedArray")).release();
  if (py::isinstance(o, masked))
    throw py::type_error(std::string(name) + " is a numpy.ma.MaskedArray, whose mask gvla does not read: pass "
                                             "the data (.filled() or .data) and the mask separately");
  return py::reinterpret_borrow<py::array>(o);
}

inline std::string dtype_str(const py::array& a) { return py::str(a.dtype()); }

template <class T>
bool has_dtype(const py::array& a) {
  return a.dtype().equal(py::dtype::of<T>()) && a.dtype().itemsize() == static_cast<py::ssize_t>(sizeof(T));
}

[[noreturn]] inline void bad_dtype(const py::array& a, const char* name, const char* want) {
  throw py::type_error(std::string(name) + " must have dtype " + want + " (native byte order), got " + dtype_str(a));
}

inline void check_aligned(const py::array& a, const char* name, std::size_t align) {
  if (reinterpret_cast<std::uintptr_t>(a.data()) % align != 0)
    throw py::value_error(std::string(name) + " is not aligned; pass numpy.ascontiguousarray(" + name + ")");
}

/// @brief A C-contiguous array of `shape` (-1 = any size); the element pointer.
template <class T>
const T* c_contiguous(const py::array& a, const char* name, std::initializer_list<py::ssize_t> shape,
                      const char* want_dtype, const char* want_shape) {
  if (!has_dtype<T>(a)) bad_dtype(a, name, want_dtype);
  if (a.ndim() != static_cast<py::ssize_t>(shape.size()))
    throw py::value_error(std::string(name) + " must have shape " + want_shape + ", got ndim " + std::to_string(a.ndim()));
  std::size_t d = 0;
  for (const py::ssize_t s : shape) {
    if (s >= 0 && a.shape(static_cast<py::ssize_t>(d)) != s)
      throw py::value_error(std::string(name) + " must have shape " + want_shape + ", got dimension " +
                            std::to_string(d) + " of size " + std::to_string(a.shape(static_cast<py::ssize_t>(d))));
    ++d;
  }
  if (a.size() > 0) {
    py::ssize_t expect = static_cast<py::ssize_t>(sizeof(T));
    for (py::ssize_t k = a.ndim() - 1; k >= 0; --k) {
      if (a.shape(k) > 1 && a.strides(k) != expect)
        throw py::value_error(std::string(name) +
                              " must be C-contiguous (no negative or gapped strides); pass numpy.ascontiguousarray(" +
                              name + ")");
      expect *= a.shape(k);
    }
    check_aligned(a, name, alignof(T));
  }
  return static_cast<const T*>(a.data());
}

/// @brief (N, 3) float32 points, read in place.
inline std::span<const Eigen::Vector3f> points_arg(const py::handle& o, const char* name) {
  const py::array a = as_array(o, name);
  const float* p = c_contiguous<float>(a, name, {-1, 3}, "float32", "(N, 3)");
  return {reinterpret_cast<const Eigen::Vector3f*>(p), static_cast<std::size_t>(a.shape(0))};
}

/// @brief An (H, W) image with contiguous rows, read in place.
template <class T>
image_view<T> image_arg(const py::array& a, const char* name) {
  if (a.ndim() != 2) throw py::value_error(std::string(name) + " must have shape (H, W), got ndim " + std::to_string(a.ndim()));
  const py::ssize_t h = a.shape(0), w = a.shape(1);
  if (h > max_image_side || w > max_image_side)
    throw raised_error{error{make_error_code(core_errc::too_large), std::string(name) + " is larger than 32768 pixels"}};
  const py::ssize_t row = a.strides(0), col = a.strides(1);
  const auto item = static_cast<py::ssize_t>(sizeof(T));
  if (h > 0 && w > 0) {
    if ((w > 1 && col != item) || (h > 1 && (row < w * item || row % item != 0)))
      throw py::value_error(std::string(name) +
                            " must have contiguous rows and a positive row stride (no negative or gapped strides); "
                            "pass numpy.ascontiguousarray(" + name + ")");
    check_aligned(a, name, alignof(T));
  }
  const py::ssize_t stride = h > 1 ? row : w * item;
  const auto* data = static_cast<const T*>(a.data());
  const std::size_t elems = h == 0 || w == 0 ? 0
                                              : static_cast<std::size_t>((h - 1) * stride / item + w);
  return unwrap(image_view<T>::create(std::span<const T>(data, elems), static_cast<int>(w), static_cast<int>(h),
                                      stride));
}

/// @brief An (H, W, 3) uint8 C-contiguous colour image, read in place.
inline image_view<rgb8> rgb_arg(const py::handle& o, const char* name) {
  const py::array a = as_array(o, name);
  const std::uint8_t* p = c_contiguous<std::uint8_t>(a, name, {-1, -1, 3}, "uint8", "(H, W, 3)");
  if (a.shape(0) > max_image_side || a.shape(1) > max_image_side)
    throw raised_error{error{make_error_code(core_errc::too_large), std::string(name) + " is larger than 32768 pixels"}};
  return {reinterpret_cast<const rgb8*>(p), static_cast<int>(a.shape(1)), static_cast<int>(a.shape(0))};
}

inline Eigen::Matrix4d matrix4_arg(const py::handle& o, const char* name) {
  const py::array a = as_array(o, name);
  const double* p = c_contiguous<double>(a, name, {4, 4}, "float64", "(4, 4)");
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = p[r * 4 + c];
  return m;
}

inline Eigen::Vector3d vector3_arg(const py::handle& o, const char* name) {
  // A tuple or list of three numbers (what object_centre returns) as well as a (3,) array.
  if (py::isinstance<py::tuple>(o) || py::isinstance<py::list>(o)) {
    const py::sequence q = py::reinterpret_borrow<py::sequence>(o);
    if (q.size() != 3)
      throw py::value_error(std::string(name) + " must have 3 values (x, y, z), got " + std::to_string(q.size()));
    Eigen::Vector3d v;
    for (int i = 0; i < 3; ++i)
      v[i] = number_value(q[static_cast<std::size_t>(i)], std::string(name) + "[" + std::to_string(i) + "]");
    return v;
  }
  if (!py::isinstance<py::array>(o))
    throw py::type_error(std::string(name) + " must be 3 numbers (a tuple, a list or a (3,) numpy.ndarray), got " +
                         type_name(o));
  const py::array a = as_array(o, name);
  if (has_dtype<float>(a)) {
    const float* p = c_contiguous<float>(a, name, {3}, "float64 or float32", "(3,)");
    return Eigen::Vector3f(p[0], p[1], p[2]).cast<double>();
  }
  const double* p = c_contiguous<double>(a, name, {3}, "float64 or float32", "(3,)");
  return {p[0], p[1], p[2]};
}

inline float finite_float(double v, const char* name, bool allow_inf = false) {
  if (std::isnan(v) || (!allow_inf && !std::isfinite(v)))
    throw py::value_error(std::string(name) + " must be " + (allow_inf ? "a number (not NaN)" : "finite") +
                          ", got " + std::to_string(v));
  return static_cast<float>(v);
}

// ---------------------------------------------------------------------------------------
// Arrays out
// ---------------------------------------------------------------------------------------

/// @brief Moves `v` into a new array of `shape` viewing `data` (which points into `*v`).
template <class T, class V>
py::array_t<T> owned(V&& v, const T* data, std::vector<py::ssize_t> shape) {
  if (data == nullptr) return py::array_t<T>(shape);
  auto* keep = new std::decay_t<V>(std::forward<V>(v));
  py::capsule base(keep, [](void* p) { delete static_cast<std::decay_t<V>*>(p); });
  // The move keeps the heap buffer, so `data` still points into `*keep`.
  return py::array_t<T>(shape, data, base);
}

inline py::array_t<float> points_out(std::vector<Eigen::Vector3f>&& xyz) {
  const auto n = static_cast<py::ssize_t>(xyz.size());
  const float* d = xyz.empty() ? nullptr : xyz.front().data();
  return owned<float>(std::move(xyz), d, {n, 3});
}

template <class T, class A>
py::array_t<T> vector_out(std::vector<T, A>&& v) {
  const auto n = static_cast<py::ssize_t>(v.size());
  const T* d = v.empty() ? nullptr : v.data();
  return owned<T>(std::move(v), d, {n});
}

inline py::array_t<double> matrix4_out(const Eigen::Matrix4d& m) {
  py::array_t<double> a({4, 4});
  auto r = a.mutable_unchecked<2>();
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) r(i, j) = m(i, j);
  return a;
}

// ---------------------------------------------------------------------------------------
// Depth, masks and the back-projection
// ---------------------------------------------------------------------------------------

/// @brief Calls `f(depth_view<T>)` for a float32 or uint16 depth array.
template <class F>
auto with_depth(const py::handle& o, std::optional<double> depth_scale, F&& f) {
  const py::array a = as_array(o, "depth");
  if (depth_scale && !(std::isfinite(*depth_scale) && *depth_scale > 0.0))
    throw raised_error{error{make_error_code(core_errc::invalid_argument), "depth_scale must be finite and > 0"}};
  if (has_dtype<float>(a)) {
    const auto img = image_arg<float>(a, "depth");
    return f(unwrap(depth_view<float>::create(img, static_cast<float>(depth_scale.value_or(1.0)))));
  }
  if (has_dtype<std::uint16_t>(a)) {
    if (!depth_scale)
      throw py::value_error("uint16 depth needs depth_scale (units per metre, e.g. 1000 for millimetres)");
    const auto img = image_arg<std::uint16_t>(a, "depth");
    return f(unwrap(depth_view<std::uint16_t>::create(img, static_cast<float>(*depth_scale))));
  }
  bad_dtype(a, "depth", "float32 (metres) or uint16 (with depth_scale)");
}

/// @brief A mask array (bool or uint8, non-zero = set), or a label image with its label.
struct mask_arg {
  std::optional<binary_mask> binary;
  std::optional<label_mask<std::uint8_t>> labels8;
  std::optional<label_mask<std::uint16_t>> labels16;
  [[nodiscard]] bool any() const noexcept { return binary || labels8 || labels16; }
};

inline mask_arg make_mask(const py::object& mask, const py::object& labels, const py::object& label) {
  mask_arg m;
  if (!mask.is_none() && !labels.is_none()) throw py::value_error("pass mask or labels, not both");
  if (!mask.is_none()) {
    const py::array a = as_array(mask, "mask");
    if (!(a.dtype().kind() == 'b' || has_dtype<std::uint8_t>(a)) || a.dtype().itemsize() != 1)
      bad_dtype(a, "mask", "bool or uint8");
    m.binary = binary_mask{image_arg<std::uint8_t>(a, "mask")};
  }
  if (!labels.is_none()) {
    if (label.is_none()) throw py::value_error("labels needs label (the instance id to keep)");
    const py::array a = as_array(labels, "labels");
    const auto v = int_value<long long>(label, "label");
    if (has_dtype<std::uint8_t>(a)) {
      if (v < 0 || v > 255) throw py::value_error("label must be in [0, 255] for uint8 labels");
      m.labels8 = label_mask<std::uint8_t>{image_arg<std::uint8_t>(a, "labels"), static_cast<std::uint8_t>(v)};
    } else if (has_dtype<std::uint16_t>(a)) {
      if (v < 0 || v > 65535) throw py::value_error("label must be in [0, 65535] for uint16 labels");
      m.labels16 = label_mask<std::uint16_t>{image_arg<std::uint16_t>(a, "labels"), static_cast<std::uint16_t>(v)};
    } else {
      bad_dtype(a, "labels", "uint8 or uint16");
    }
  } else if (!label.is_none()) {
    throw py::value_error("label given without labels");
  }
  return m;
}

template <class F>
auto with_mask(const mask_arg& m, F&& f) {
  if (m.binary) return f(*m.binary);
  if (m.labels8) return f(*m.labels8);
  return f(*m.labels16);
}


inline camera make_camera(double fx, double fy, double cx, double cy, int_param<int, "width"> width,
                          int_param<int, "height"> height, const py::object& T) {
  camera c;
  c.intrinsics = unwrap(pinhole::create(fx, fy, cx, cy, width, height));
  if (!T.is_none()) c.T_world_camera = unwrap(make_isometry(matrix4_arg(T, "T_world_camera")));
  return c;
}

// ---------------------------------------------------------------------------------------
// Backends and reports
// ---------------------------------------------------------------------------------------

/// @brief A Python exception (or a result Python cannot convert) as the backend's error.
inline error python_error(const char* method, const std::exception& e) {
  return error{make_error_code(backend_errc::internal), std::string("Python ") + method + "() raised: " + e.what()};
}

/// @brief The error of a Python exception raised by a backend: a `gvla.Error` (for instance
/// from gvla.OpenAIChat inside a Python LLM) keeps its category, code and message; any other
/// exception is `python_error`. Call with the GIL held.
inline error backend_error(const char* method, const py::error_already_set& e) {
  if (exceptions().base != nullptr && e.matches(exceptions().base)) {
    const py::object v = e.value();
    if (py::hasattr(v, "category") && py::hasattr(v, "code")) {
      const std::string category = py::cast<std::string>(v.attr("category"));
      if (const std::error_category* c = category_named(category)) {
        error out{std::error_code(py::cast<int>(v.attr("code")), *c),
                  py::hasattr(v, "message") ? py::cast<std::string>(v.attr("message")) : std::string(py::str(v))};
        if (py::hasattr(v, "offset") && !v.attr("offset").is_none()) out.offset = py::cast<std::size_t>(v.attr("offset"));
        if (py::hasattr(v, "index") && !v.attr("index").is_none()) out.index = py::cast<std::size_t>(v.attr("index"));
        return out;
      }
    }
  }
  return python_error(method, e);
}

inline object_role role_arg(const std::string& s) {
  if (s == "target") return object_role::target;
  if (s == "obstacle") return object_role::obstacle;
  if (s == "other") return object_role::other;
  throw py::value_error("role must be 'target', 'obstacle' or 'other', got '" + s + "'");
}

inline py::list messages_out(const std::vector<chat_message>& msgs) {
  py::list out;
  for (const chat_message& m : msgs) {
    py::dict d;
    d["role"] = std::string(to_string(m.role));
    d["content"] = m.content;
    out.append(d);
  }
  return out;
}

/// @brief Chat messages from a list of `{'role': 'system'|'user'|'assistant', 'content': str}`
/// dicts (the `messages_out` shape); another role, a missing or unknown key is a `ValueError`.
inline std::vector<chat_message> messages_arg(const py::handle& o) {
  if (!py::isinstance<py::list>(o) && !py::isinstance<py::tuple>(o))
    throw py::type_error("messages must be a list of {'role', 'content'} dicts, got " + type_name(o));
  std::vector<chat_message> out;
  for (const py::handle& h : o) {
    if (!py::isinstance<py::dict>(h)) throw py::type_error("a message is a {'role', 'content'} dict, got " + type_name(h));
    const py::dict d = strict_dict(h, "message", {"role", "content"});
    if (!d.contains("role") || !d.contains("content")) throw py::value_error("a message needs 'role' and 'content'");
    const std::string role = text_value(d["role"], "message['role']");
    chat_message m;
    if (role == "system")
      m.role = chat_role::system;
    else if (role == "user")
      m.role = chat_role::user;
    else if (role == "assistant")
      m.role = chat_role::assistant;
    else
      throw py::value_error("role must be 'system', 'user' or 'assistant', got '" + role + "'");
    m.content = text_value(d["content"], "message['content']");
    out.push_back(std::move(m));
  }
  return out;
}

inline py::dict error_dict(const error& e) {
  py::dict d;
  d["category"] = std::string(e.code.category().name());
  d["code"] = e.code.value();
  d["code_name"] = code_name(e.code);
  d["message"] = e.message;
  d["offset"] = e.offset ? py::object(py::int_(*e.offset)) : py::object(py::none());
  d["index"] = e.index ? py::object(py::int_(*e.index)) : py::object(py::none());
  d["what"] = e.what();
  return d;
}

/// @brief The options dict of the Python LLM protocol (what `py_llm` passes): temperature,
/// max_tokens, stop, seed, constraint 'none' | 'gbnf' | 'json_schema', constraint_text (the
/// grammar or the schema), constraint_gbnf (a schema's GBNF twin); None = unset.
inline completion_options options_arg(const py::handle& o) {
  completion_options opt;
  if (o.is_none()) return opt;
  if (!py::isinstance<py::dict>(o)) throw py::type_error("options must be a dict, got " + type_name(o));
  const py::dict d = strict_dict(o, "completion", {"temperature", "max_tokens", "stop", "seed", "constraint",
                                                  "constraint_text", "constraint_gbnf"}, "option");
  const auto get = [&d](const char* k) { return d.contains(k) ? py::object(d[k]) : py::object(py::none()); };
  opt.temperature = value_as<std::optional<double>>(get("temperature"), "options['temperature']");
  opt.max_tokens = value_as<std::optional<int>>(get("max_tokens"), "options['max_tokens']");
  if (const auto v = get("stop"); !v.is_none()) opt.stop = py::cast<std::vector<std::string>>(v);
  opt.seed = value_as<std::optional<std::uint64_t>>(get("seed"), "options['seed']");
  if (const auto v = get("constraint"); !v.is_none()) {
    const std::string c = text_value(v, "options['constraint']");
    if (c == "none")
      opt.constraint.type = output_constraint::kind::none;
    else if (c == "gbnf")
      opt.constraint.type = output_constraint::kind::gbnf;
    else if (c == "json_schema")
      opt.constraint.type = output_constraint::kind::json_schema;
    else
      throw py::value_error("constraint must be 'none', 'gbnf' or 'json_schema', got '" + c + "'");
  }
  if (const auto v = get("constraint_text"); !v.is_none()) opt.constraint.text = text_value(v, "options['constraint_text']");
  if (const auto v = get("constraint_gbnf"); !v.is_none()) opt.constraint.gbnf = text_value(v, "options['constraint_gbnf']");
  return opt;
}

/// @brief A completion as the Python LLM protocol answers it: dict(text, reasoning, finish, usage).
inline py::dict completion_out(const completion& c) {
  py::dict d;
  d["text"] = c.text;
  d["reasoning"] = c.reasoning;
  d["finish"] = std::string(to_string(c.finish));
  py::dict usage;
  usage["prompt_tokens"] = c.usage.prompt_tokens;
  usage["completion_tokens"] = c.usage.completion_tokens;
  d["usage"] = usage;
  return d;
}

// ---------------------------------------------------------------------------------------
// Results shared by the module's parts
// ---------------------------------------------------------------------------------------

/// @brief (K, C) float64 rows from a vector of fixed-size vectors.
template <class V>
py::array_t<double> rows_out(const std::vector<V>& v) {
  constexpr auto C = static_cast<py::ssize_t>(V::RowsAtCompileTime);
  std::vector<double> flat;
  flat.reserve(v.size() * static_cast<std::size_t>(C));
  for (const V& x : v) flat.insert(flat.end(), x.data(), x.data() + C);
  const double* d = flat.empty() ? nullptr : flat.data();
  return owned<double>(std::move(flat), d, {static_cast<py::ssize_t>(v.size()), C});
}

/// @brief A waypoint as dict(kind, p_world, q_world_tcp (w, x, y, z), gripper_closed).
inline py::dict waypoint_out(const ee_waypoint& w) {
  py::dict d;
  d["kind"] = std::string(to_string(w.kind));
  d["p_world"] = py::make_tuple(w.p_world.x(), w.p_world.y(), w.p_world.z());
  d["q_world_tcp"] = py::make_tuple(w.q_world_tcp.w(), w.q_world_tcp.x(), w.q_world_tcp.y(), w.q_world_tcp.z());
  d["gripper_closed"] = w.gripper_closed;
  return d;
}

inline py::list waypoints_out(const std::vector<ee_waypoint>& ws) {
  py::list out;
  for (const ee_waypoint& w : ws) out.append(waypoint_out(w));
  return out;
}

/// @brief A locator's answer as dict(objects [dict(label, role, points_n (K, 2), negatives_n)], warnings, texts).
inline py::dict location_out(const location_answer& a) {
  py::dict d;
  py::list objects;
  for (const located_object& o : a.objects) {
    py::dict od;
    od["label"] = o.label;
    od["role"] = std::string(to_string(o.role));
    od["points_n"] = rows_out(o.points_n);
    od["negatives_n"] = rows_out(o.negatives_n);
    objects.append(od);
  }
  d["objects"] = objects;
  d["warnings"] = a.warnings;
  d["texts"] = a.texts;
  return d;
}


// ---------------------------------------------------------------------------------------
// Knowledge items
// ---------------------------------------------------------------------------------------

/// @brief A knowledge item as Python sees it: dict(id, title, description, content,
/// outcome 'success' | 'failure', source_task, tags [str], created_unix_ms, revision,
/// embedding (D,) float32, empty when the bank computes it).
inline py::dict item_out(const knowledge_item& it) {
  py::dict d;
  d["id"] = it.id;
  d["title"] = it.title;
  d["description"] = it.description;
  d["content"] = it.content;
  d["outcome"] = std::string(to_string(it.source_outcome));
  d["source_task"] = it.source_task;
  d["tags"] = it.tags;
  d["created_unix_ms"] = it.created_unix_ms;
  d["revision"] = it.revision;
  py::array_t<float> e(static_cast<py::ssize_t>(it.embedding.size()));
  if (!it.embedding.empty()) std::memcpy(e.mutable_data(), it.embedding.data(), it.embedding.size() * sizeof(float));
  d["embedding"] = e;
  return d;
}

/// @brief A knowledge item from a dict of the `item_out` shape: every key but `title` may be
/// left out (its default: empty, outcome 'success', time 0, revision 0); an unknown key is a
/// `ValueError` (a misspelt field is never dropped silently).
inline knowledge_item item_arg(const py::handle& o) {
  if (!py::isinstance<py::dict>(o)) throw py::type_error("a knowledge item is a dict (title, description, content, ...), got " + type_name(o));
  const py::dict d = strict_dict(o, "knowledge item", {"id", "title", "description", "content", "outcome", "source_task",
                                                      "tags", "score", "created_unix_ms", "revision", "embedding"});
  knowledge_item it;
  const auto field = [&d](const char* k, auto& out) {
    if (d.contains(k)) out = value_as<std::decay_t<decltype(out)>>(d[k], "knowledge item['" + std::string(k) + "']");
  };
  field("id", it.id);
  field("title", it.title);
  field("description", it.description);
  field("content", it.content);
  field("source_task", it.source_task);
  if (d.contains("outcome")) {
    const std::string v = text_value(d["outcome"], "knowledge item['outcome']");
    if (v == "success")
      it.source_outcome = outcome::success;
    else if (v == "failure")
      it.source_outcome = outcome::failure;
    else
      throw py::value_error("outcome must be 'success' or 'failure', got '" + v + "'");
  }
  if (d.contains("tags")) it.tags = py::cast<std::vector<std::string>>(d["tags"]);
  field("created_unix_ms", it.created_unix_ms);
  field("revision", it.revision);
  if (d.contains("embedding") && !d["embedding"].is_none()) {
    const py::array a = as_array(d["embedding"], "embedding");
    const float* e = c_contiguous<float>(a, "embedding", {-1}, "float32", "(D,)");
    it.embedding.assign(e, e + a.shape(0));
  }
  return it;
}

// ---------------------------------------------------------------------------------------
// The module's parts, one translation unit each (registered by gvla_module.cpp)
// ---------------------------------------------------------------------------------------

/// @brief Frame and file readers, trajectory assembly, demonstration export, record/replay tapes.
void bind_io(py::module_& m);
/// @brief The knowledge bank and the HTTP clients (chat LLM, vision locator).
void bind_services(py::module_& m);

}  // namespace gvla::python

namespace pybind11::detail {

/// @brief Python ints to `gvla::python::int_param` (its doc says what is refused, and how).
template <class T, gvla::python::param_name Name, T Lo, T Hi>
struct type_caster<gvla::python::int_param<T, Name, Lo, Hi>> {
  using param_type = gvla::python::int_param<T, Name, Lo, Hi>;
  PYBIND11_TYPE_CASTER(param_type, const_name("int"));
  bool load(handle src, bool /*convert*/) {
    value.value = gvla::python::int_value<T>(src, Name.text, Lo, Hi);
    return true;
  }
  static handle cast(const param_type& v, return_value_policy, handle) { return int_(v.value).release(); }
};

/// @brief Python str (or bytes) to `gvla::python::text_param`.
template <gvla::python::param_name Name>
struct type_caster<gvla::python::text_param<Name>> {
  using param_type = gvla::python::text_param<Name>;
  PYBIND11_TYPE_CASTER(param_type, const_name("str"));
  bool load(handle src, bool /*convert*/) {
    value.value = gvla::python::text_value(src, Name.text);
    return true;
  }
  static handle cast(const param_type& v, return_value_policy, handle) { return str(v.value).release(); }
};

}  // namespace pybind11::detail
