// SPDX-License-Identifier: Apache-2.0
#pragma once

/// @file
/// @brief A VLM over HTTP as the point front end's locator: `openai_vision_locator` sends
/// the ASM prompt with the frame as a base64 PNG data URL to an OpenAI-compatible chat
/// server and parses the labelled points it answers. Models `object_locator` (the
/// instruction's objects) and `point_locator` (one object on a zoom-in crop).
///
/// Targets `gvla::http` and `gvla::io` (http_wire.hpp for the transport, stb for the PNG).
///
/// **The request** (POST `{base_url}{chat_path}`, through `detail::post_with_retries`, so
/// with the chat client's retries, backoff, Retry-After, deadline and size caps; see
/// backends/http_llm.hpp). The OpenAI vision message, which vLLM, llama.cpp's server with a
/// multimodal projector (`--mmproj`), Ollama's `/v1` endpoint and OpenAI accept:
/// ```
/// {"model": M, "messages": [
///    {"role": "system", "content": SYSTEM},                       // only when set
///    {"role": "user", "content": [
///       {"type": "text", "text": PROMPT},
///       {"type": "image_url", "image_url": {"url": "data:image/png;base64,..."}}]}],
///  "temperature": 0, "stream": false, ...}
/// ```
/// plus `max_tokens` / `seed` when set and the output constraint in the dialect's field
/// (`make_chat_request`: llama.cpp `grammar`, vLLM `guided_grammar` / `guided_json`, OpenAI
/// `response_format`).
///
/// **Prompts.** `locate_objects(rgb, instruction)` sends `build_asm_prompt(instruction,
/// objects_template)` (the paper's ASM prompt by default). `locate(rgb, query)` is the
/// zoom-in re-localisation on a crop, where `query` is the object's label: it sends
/// `build_asm_prompt(query, point_template)` (`default_point_template`: the same answer
/// format, asking for points on the one object named). With the JSON-schema constraint
/// `json_answer_note` is appended to either prompt and the answer is read by
/// `parse_asm_json`; otherwise by `parse_asm_answer` (tolerant unless `parse.strict`).
///
/// **The image.** The view is encoded as an 8-bit RGB PNG (`io::encode_png`, which reads
/// any row stride, so a strided sub-view of a larger frame is sent as exactly its own
/// pixels). A view whose longer side exceeds `max_image_side` is first downscaled by an
/// area average (each output pixel the mean of its integer block of source pixels) to that
/// longer side, keeping the aspect ratio: the answer's points are normalised, so they hold
/// for the full view unchanged. Base64 is RFC 4648 section 4 with padding (`base64_encode`).
///
/// **Answers and retries.** Every answer's content text (after the client split off a
/// `reasoning_content` or inline `<think>` block) is kept, one per attempt, in
/// `location_answer::texts`. An answer that does not parse (or parses to no object, or is
/// cut at the token limit and does not parse) is a failed attempt: with `feedback_retry`
/// the model's answer and a user message stating the error are appended to the chat and
/// it is asked again (the image stays in the first message), else the same request is
/// sent again; at most `max_answer_attempts` asks in total. The whole call (every ask, every
/// HTTP retry and wait) ends within `http.call_timeout_s`.
///
/// Roles: the ASM answer has none; the first object is `object_role::target`, the rest
/// `object_role::other` (as `lift_answer`).
///
/// **Errors** (never exceptions; each a specific code):
///  - `backend_errc::invalid_settings` naming the field (`validate()`, before any request);
///  - `perception_errc::empty_query` / `bad_template` / ... from `build_asm_prompt`;
///  - `core_errc::empty_input` (an empty view) or `too_large` from the PNG encoder;
///  - the transport's `backend_errc` (`unavailable`, `timeout`, `rate_limited`,
///    `server_error`, `bad_request`, `unauthorized`, `bad_response` for a body that is not
///    a chat completion, `refused`), returned at once: transport failures are retried by
///    the HTTP layer, not re-asked;
///  - after `max_answer_attempts` unreadable answers: `perception_errc::no_points` when
///    the last answer was empty or an empty list (`parse_errc::empty_answer`), else the
///    last answer's `gvla.parse` code (`unexpected_character`, `bad_tuple`,
///    `value_out_of_range`, ...), its offset, and a message naming the attempts with the
///    start of every answer text; `ask` keeps the texts in full;
///  - `locate`: `perception_errc::no_points` when the answer holds no point.
///
/// Thread-safety: `locate_objects`, `locate` and `ask` are const and thread-safe (each
/// request uses its own connection; `settings` must not change meanwhile).

#include "gvla/backends/fixed_locator.hpp"
#include "gvla/core/image.hpp"
#include "gvla/core/result.hpp"
#include "gvla/io/png.hpp"
#include "gvla/perception/asm_grammar.hpp"
#include "gvla/perception/asm_parser.hpp"
#include "gvla/perception/asm_prompt.hpp"
#include "gvla/perception/concepts.hpp"
#include "gvla/perception/mask_predictor.hpp"

#include "gvla/backends/http_llm.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace gvla {

/// @brief Base64 of `bytes`, RFC 4648 section 4 (alphabet `A-Za-z0-9+/`, `=` padding, no
/// line breaks). Example: `base64_encode(bytes_of("foob")) == "Zm9vYg=="`.
[[nodiscard]] inline std::string base64_encode(std::span<const std::uint8_t> bytes) {
  static constexpr char alphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 3 <= bytes.size(); i += 3) {
    const std::uint32_t v = (std::uint32_t{bytes[i]} << 16) | (std::uint32_t{bytes[i + 1]} << 8) | bytes[i + 2];
    out += alphabet[(v >> 18) & 63];
    out += alphabet[(v >> 12) & 63];
    out += alphabet[(v >> 6) & 63];
    out += alphabet[v & 63];
  }
  if (const std::size_t rest = bytes.size() - i; rest > 0) {
    const std::uint32_t v = (std::uint32_t{bytes[i]} << 16) | (rest == 2 ? std::uint32_t{bytes[i + 1]} << 8 : 0u);
    out += alphabet[(v >> 18) & 63];
    out += alphabet[(v >> 12) & 63];
    out += rest == 2 ? alphabet[(v >> 6) & 63] : '=';
    out += '=';
  }
  return out;
}

/// @brief The zoom-in prompt of `openai_vision_locator::locate`: `{quest}` is the object's
/// label; the answer format is the ASM prompt's, so the same parser and grammar apply.
inline constexpr std::string_view default_point_template =
    "In the image, please locate the object described in <quest>{quest}</quest>.\n"
    "\n"
    "Provide a list of points on that object only.\n"
    "\n"
    "Format your answer as a list of tuples enclosed by <ans> and </ans> tags. For example:\n"
    "<ans>[[cube,(0.25, 0.21),(0.22, 0.23),(0.23, 0.24)]]</ans>\n"
    "\n"
    "The tuple denotes the x, y location of the object in the image.\n"
    "Give more than 3 points.\n"
    "\n"
    "The coordinates should be floats ranging between 0 and 1, indicating the relative locations of the "
    "points in the image, with (0,0) at the bottom-left corner.\n";

/// @brief Appended to the prompt when the answer is constrained by the JSON schema.
inline constexpr std::string_view json_answer_note =
    "\nAnswer with JSON only, in this form (points as [x, y]): "
    "{\"objects\": [{\"label\": \"cube\", \"points\": [[0.25, 0.21], [0.22, 0.23], [0.23, 0.24]]}]}\n";

/// @brief Settings of `openai_vision_locator`. Plain data; copy and change freely.
struct vision_locator_settings {
  http_client_settings http{};  ///< server, model, dialect, timeouts, retries, size caps (http_llm.hpp)
  std::string system_prompt{};  ///< sent as a system message first when non-empty
  std::string objects_template{default_asm_template};   ///< `locate_objects`' prompt; `{quest}` = the instruction
  std::string point_template{default_point_template};   ///< `locate`'s prompt; `{quest}` = the query (a label)
  /// How the answer is read: `coordinates` (`unit`, or `grid_1000` for models answering
  /// on a 0..1000 grid; then give templates that ask for it), `min_points`, `limits`,
  /// `strict`, and `form` (also the bounds of the grammar / schema constraint).
  asm_parse_options parse{};
  /// `none`, `gbnf` (the canonical ASM text, `asm_gbnf(parse.form)`) or `json_schema`
  /// (`asm_json_schema(parse.form)`, with its GBNF twin for llama.cpp). A constraint needs
  /// `parse.coordinates == unit`. A reasoning model wants `parse.form.reasoning = true`.
  output_constraint::kind constraint{output_constraint::kind::none};
  std::optional<double> temperature{0.0};  ///< when set: finite and >= 0
  std::optional<int> max_tokens{};         ///< when set: >= 1
  std::optional<std::uint64_t> seed{};     ///< any value
  int max_answer_attempts{3};  ///< asks in total while the answer does not parse, >= 1
  bool feedback_retry{true};   ///< re-ask with the answer and its error in the chat (else the same request again)
  /// Longer side of the image sent, pixels (>= 16), or 0 to send every view as it is.
  int max_image_side{1536};
  /// OpenAI's `image_url.detail` ("low", "high" or "auto"); empty = not sent.
  std::string image_detail{};

  /// @brief Nothing, or `backend_errc::invalid_settings` naming the first field outside its
  /// domain (nested settings' messages follow their field's name).
  [[nodiscard]] result<void> validate() const {
    constexpr auto code = backend_errc::invalid_settings;
    if (auto ok = nested_settings(code, "vision_locator_settings::http", http.validate()); !ok) return ok;
    const auto check_template = [&](const char* name, const std::string& t) -> result<void> {
      if (auto p = build_asm_prompt("x", t); !p) return make_error(code, std::string(name) + ": " + p.error().message, p.error().offset);
      return {};
    };
    if (auto ok = check_template("vision_locator_settings::objects_template", objects_template); !ok) return ok;
    if (auto ok = check_template("vision_locator_settings::point_template", point_template); !ok) return ok;
    if (auto ok = nested_settings(code, "vision_locator_settings::parse", parse.validate()); !ok) return ok;
    if (constraint != output_constraint::kind::none && constraint != output_constraint::kind::gbnf &&
        constraint != output_constraint::kind::json_schema)
      return setting_error(code, "vision_locator_settings::constraint", "must be none, gbnf or json_schema", constraint);
    if (constraint != output_constraint::kind::none && parse.coordinates != asm_coordinates::unit)
      return setting_error(code, "vision_locator_settings::constraint",
                           "needs parse.coordinates == unit (the grammar admits [0, 1] only)", constraint);
    if (temperature && !(std::isfinite(*temperature) && *temperature >= 0.0))
      return setting_error(code, "vision_locator_settings::temperature", "must be finite and >= 0", *temperature);
    if (max_tokens && *max_tokens < 1)
      return setting_error(code, "vision_locator_settings::max_tokens", "must be >= 1", *max_tokens);
    if (max_answer_attempts < 1)
      return setting_error(code, "vision_locator_settings::max_answer_attempts", "must be >= 1", max_answer_attempts);
    if (max_image_side != 0 && (max_image_side < 16 || max_image_side > gvla::max_image_side))
      return setting_error(code, "vision_locator_settings::max_image_side",
                           "must be 0 or in [16, " + std::to_string(gvla::max_image_side) + "]", max_image_side);
    if (!image_detail.empty() && image_detail != "low" && image_detail != "high" && image_detail != "auto")
      return setting_error(code, "vision_locator_settings::image_detail", "must be empty, low, high or auto", image_detail);
    return {};
  }
};

/// @brief Everything one ask produced: the answer (or the error) and every attempt's text
/// and error, kept in full also when the ask fails.
struct vision_exchange {
  result<location_answer> answer{location_answer{}};
  std::vector<std::string> texts;    ///< every answer's content text, in order
  std::vector<error> attempt_errors;  ///< the error of every failed attempt, in order
};

namespace detail {

/// @brief Whether `rgb` is sent downscaled: its longer side exceeds `max_side` (0 = never).
[[nodiscard]] inline bool needs_downscale(const image_view<rgb8>& rgb, int max_side) noexcept {
  return max_side > 0 && std::max(rgb.width(), rgb.height()) > max_side;
}

/// @brief `rgb` with its longer side `max_side` (area average of integer blocks).
/// @pre `needs_downscale(rgb, max_side)`.
[[nodiscard]] inline image<rgb8> downscale_to_side(const image_view<rgb8>& rgb, int max_side) {
  const int w = rgb.width(), h = rgb.height();
  const int longer = std::max(w, h);
  const auto scaled = [&](int side) {
    return std::max(1, static_cast<int>((static_cast<long long>(side) * max_side + longer / 2) / longer));
  };
  const int nw = scaled(w), nh = scaled(h);
  image<rgb8> out(nw, nh);
  for (int y = 0; y < nh; ++y) {
    const int y0 = static_cast<int>(static_cast<long long>(y) * h / nh);
    const int y1 = std::max(y0 + 1, static_cast<int>(static_cast<long long>(y + 1) * h / nh));
    for (int x = 0; x < nw; ++x) {
      const int x0 = static_cast<int>(static_cast<long long>(x) * w / nw);
      const int x1 = std::max(x0 + 1, static_cast<int>(static_cast<long long>(x + 1) * w / nw));
      std::uint64_t r = 0, g = 0, b = 0;
      for (int yy = y0; yy < y1; ++yy)
        for (int xx = x0; xx < x1; ++xx) {
          const rgb8 p = rgb(xx, yy);
          r += p.r;
          g += p.g;
          b += p.b;
        }
      const std::uint64_t n = static_cast<std::uint64_t>(y1 - y0) * static_cast<std::uint64_t>(x1 - x0);
      out(x, y) = rgb8{static_cast<std::uint8_t>((r + n / 2) / n), static_cast<std::uint8_t>((g + n / 2) / n),
                       static_cast<std::uint8_t>((b + n / 2) / n)};
    }
  }
  return out;
}

/// @brief The first `n` bytes of `text` on one line, for error messages.
[[nodiscard]] inline std::string answer_excerpt(std::string_view text, std::size_t n = 120) {
  std::string s(text.substr(0, n));
  while (!s.empty() && (static_cast<unsigned char>(s.back()) & 0xC0) == 0x80 && s.size() == n) s.pop_back();
  for (char& c : s)
    if (c == '\n' || c == '\r' || c == '\t') c = ' ';
  return "\"" + s + (text.size() > n ? "...\"" : "\"");
}

}  // namespace detail

/// @brief A VLM behind an OpenAI-compatible server (vLLM, llama.cpp's server with
/// `--mmproj`, Ollama, OpenAI) that answers the ASM points. Models `object_locator` and
/// `point_locator`; see the file doc for the request, the retries and the errors.
///
/// Example:
/// @code
///   gvla::openai_vision_locator vlm;
///   vlm.settings.http.base_url = "http://127.0.0.1:8000";
///   vlm.settings.http.model = "Qwen/Qwen2.5-VL-7B-Instruct";
///   auto answer = vlm.locate_objects(frame.rgb, "put the banana in the bowl");
///   if (answer) for (const auto& o : answer->objects) use(o.label, o.points_n);
/// @endcode
class openai_vision_locator {
 public:
  openai_vision_locator() = default;
  explicit openai_vision_locator(vision_locator_settings settings) : settings(std::move(settings)) {}

  /// @brief The instruction's objects with normalised points (`object_locator`).
  /// @param rgb the image (any row stride); @param instruction the task text (non-empty).
  [[nodiscard]] result<location_answer> locate_objects(image_view<rgb8> rgb, std::string_view instruction) const {
    return std::move(ask(rgb, instruction, settings.objects_template).answer);
  }

  /// @brief Points on the object `query` names (`point_locator`; the zoom-in crops):
  /// normalised coordinates of `rgb`. The points of the answer's objects whose label equals
  /// `query` (ASCII case and surrounding spaces ignored), else of every object (a model
  /// that renamed the one object asked for). `perception_errc::no_points` when none.
  [[nodiscard]] result<std::vector<Eigen::Vector2d>> locate(image_view<rgb8> rgb, std::string_view query) const {
    auto a = std::move(ask(rgb, query, settings.point_template).answer);
    if (!a) return forward_error(std::move(a.error()));
    const auto norm = [](std::string_view s) {
      const auto b = s.find_first_not_of(" \t\r\n");
      const auto e = s.find_last_not_of(" \t\r\n");
      std::string o(b == std::string_view::npos ? std::string_view{} : s.substr(b, e - b + 1));
      for (char& c : o)
        if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
      return o;
    };
    const std::string q = norm(query);
    std::vector<Eigen::Vector2d> matching, all;
    for (const auto& o : a->objects) {
      all.insert(all.end(), o.points_n.begin(), o.points_n.end());
      if (norm(o.label) == q) matching.insert(matching.end(), o.points_n.begin(), o.points_n.end());
    }
    std::vector<Eigen::Vector2d> out = matching.empty() ? std::move(all) : std::move(matching);
    if (out.empty()) return make_error(perception_errc::no_points, "the answer holds no point for '" + std::string(query) + "'");
    return out;
  }

  /// @brief One ask with `template_text` (`{quest}` = `quest`), with every attempt kept.
  [[nodiscard]] vision_exchange ask(image_view<rgb8> rgb, std::string_view quest, std::string_view template_text) const {
    vision_exchange ex;
    const auto fail = [&ex](tl::unexpected<error> e) {
      ex.answer = std::move(e);
      return std::move(ex);
    };
    if (auto ok = settings.validate(); !ok) return fail(forward_error(ok.error()));
    auto prompt = build_asm_prompt(quest, template_text);
    if (!prompt) return fail(forward_error(prompt.error()));
    const bool json = settings.constraint == output_constraint::kind::json_schema;
    if (json) *prompt += json_answer_note;
    if (rgb.empty()) return fail(make_error(core_errc::empty_input, "the image to locate in is empty"));
    // A view within the bound is encoded as it is (the encoder reads any row stride).
    const bool scale = detail::needs_downscale(rgb, settings.max_image_side);
    const image<rgb8> scaled = scale ? detail::downscale_to_side(rgb, settings.max_image_side) : image<rgb8>{};
    auto png = io::encode_png(scale ? scaled.view() : rgb);
    if (!png) return fail(forward_error(png.error()));

    completion_options opt;
    opt.temperature = settings.temperature;
    opt.max_tokens = settings.max_tokens;
    opt.seed = settings.seed;
    if (settings.constraint != output_constraint::kind::none)
      opt.constraint = asm_constraint(settings.constraint, settings.parse.form);
    nlohmann::json body = make_chat_request(settings.http, {}, opt);
    nlohmann::json image_url{{"url", "data:image/png;base64," + base64_encode(*png)}};
    if (!settings.image_detail.empty()) image_url["detail"] = settings.image_detail;
    nlohmann::json& msgs = body["messages"];
    if (!settings.system_prompt.empty()) msgs.push_back({{"role", "system"}, {"content", settings.system_prompt}});
    msgs.push_back({{"role", "user"},
                    {"content", nlohmann::json::array({{{"type", "text"}, {"text", *prompt}},
                                                       {{"type", "image_url"}, {"image_url", std::move(image_url)}}})}});

    using clock = std::chrono::steady_clock;
    const auto start = clock::now();
    http_client_settings http = settings.http;
    const int attempts = settings.max_answer_attempts;
    for (int attempt = 1; attempt <= attempts; ++attempt) {
      http.call_timeout_s = settings.http.call_timeout_s - std::chrono::duration<double>(clock::now() - start).count();
      if (http.call_timeout_s <= 0)
        return fail(make_error(backend_errc::timeout, "the call deadline of " + std::to_string(settings.http.call_timeout_s) +
                                                          " s passed after " + std::to_string(attempt - 1) + " answer(s)"));
      auto raw = detail::post_with_retries(http, http.chat_path,
                                           body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
      if (!raw) return fail(forward_error(std::move(raw).error()));
      auto c = parse_chat_response(*raw);
      if (!c) return fail(forward_error(std::move(c).error()));
      ex.texts.push_back(c->text);
      auto parsed = json ? parse_asm_json(c->text, settings.parse) : parse_asm_answer(c->text, settings.parse);
      if (parsed) {
        location_answer out = to_location_answer(std::move(*parsed), {});
        out.texts = ex.texts;  // every attempt's text, the parsed one last
        ex.answer = std::move(out);
        return ex;
      }
      error e = std::move(parsed.error());
      const bool cut = c->finish == finish_reason::length;
      if (cut) e.message += " (the answer was cut at the token limit)";
      ex.attempt_errors.push_back(e);
      if (attempt == attempts) break;
      if (settings.feedback_retry) {
        std::string feedback = cut ? "Your previous answer was cut off before it ended, so it cannot be used. Keep it short. "
                                   : "Your answer could not be read: " + std::string(e.code.message()) + ": " + e.message +
                                         (e.offset ? " (at byte " + std::to_string(*e.offset) + ")" : "") + ". ";
        feedback += json ? "Answer again with the JSON object only."
                         : "Answer again with the list of labelled points enclosed by <ans> and </ans> tags.";
        msgs.push_back({{"role", "assistant"}, {"content", c->text}});
        msgs.push_back({{"role", "user"}, {"content", std::move(feedback)}});
      }
    }
    const error& last = ex.attempt_errors.back();
    std::string m = "no readable answer after " + std::to_string(attempts) + " attempt" + (attempts == 1 ? "" : "s") +
                    "; last: " + last.what() + "; answers:";
    for (std::size_t i = 0; i < ex.texts.size(); ++i)
      m += " [" + std::to_string(i + 1) + "] " + detail::answer_excerpt(ex.texts[i]);
    const bool empty = last.code == parse_errc::empty_answer ||
                       ex.texts.back().find_first_not_of(" \t\r\n") == std::string::npos;
    ex.answer = tl::unexpected<error>(error{empty ? make_error_code(perception_errc::no_points) : last.code, std::move(m),
                                            empty ? std::nullopt : last.offset, last.index});
    return ex;
  }

  vision_locator_settings settings{};
};
static_assert(object_locator<openai_vision_locator>, "openai_vision_locator must model gvla::object_locator");
static_assert(point_locator<openai_vision_locator>, "openai_vision_locator must model gvla::point_locator");

}  // namespace gvla
