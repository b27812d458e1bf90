// SPDX-License-Identifier: Apache-2.0
// gvla: try each stage of the library on files, from scripts. `gvla --help` lists the
// subcommands; `gvla <subcommand> --help` explains one.
#include "cli.hpp"

#include <algorithm>
#include <cstdlib>
#include <exception>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace {

/// Keeps freed heap memory in the process. The region predictor and the evaluation build
/// frame-sized buffers per click; with glibc's dynamic thresholds each run of them past the
/// trim threshold went back to the system and was faulted in again by the next click, a
/// third of `gvla segment --eval-labels`' time on a VM whose page faults cost 8.6 us
/// (56k faults for M2T2's 12 clicks: 1.31 s, 0.88 s with this). A short-lived tool can keep
/// it; `GLIBC_TUNABLES`, when set, is left to decide.
void keep_freed_memory() {
#if defined(__GLIBC__)
  if (std::getenv("GLIBC_TUNABLES") != nullptr) return;
  mallopt(M_MMAP_THRESHOLD, 16 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
#endif
}

int print_help(std::ostream& out) {
  out << "usage: gvla <subcommand> [options]\n\nsubcommands:\n";
  auto cmds = gvla::cli::registry();
  std::sort(cmds.begin(), cmds.end(), [](const auto& a, const auto& b) { return a.name < b.name; });
  for (const auto& c : cmds) out << "  " << c.name << std::string(c.name.size() < 16 ? 16 - c.name.size() : 1, ' ') << c.summary << "\n";
  out << "\n`gvla <subcommand> --help` explains one. Results are JSON on stdout; errors are JSON on\n"
         "stderr with exit code 1 (bad data) or 2 (bad usage).\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  keep_freed_memory();
  if (argc < 2) {
    print_help(std::cerr);
    return 2;
  }
  const std::string name = argv[1];
  if (name == "--help" || name == "-h" || name == "help") return print_help(std::cout);
  for (const auto& c : gvla::cli::registry()) {
    if (c.name != name) continue;
    std::string err;
    auto a = gvla::cli::args::parse(argc - 2, argv + 2, c.flags, err, &c.options);
    if (!a) return gvla::cli::usage_error(std::cerr, err);
    if (a->has("help")) {
      std::cout << c.usage;
      return 0;
    }
    std::set<std::string> known = c.options;
    known.insert(c.flags.begin(), c.flags.end());
    if (auto u = a->unknown(known); !u.empty()) return gvla::cli::usage_error(std::cerr, "unknown option --" + gvla::cli::clipped_arg(u.front()));
    try {
      return c.run(*a, std::cout, std::cerr);
    } catch (const std::bad_alloc&) {
      return gvla::cli::usage_error(std::cerr, "out of memory");
    } catch (const std::exception& e) {
      nlohmann::json j{{"error", {{"category", "gvla.cli"}, {"code", 3}, {"name", "exception"}, {"message", e.what()}}}};
      std::cerr << j.dump(-1, ' ', false, gvla::cli::replace_invalid) << "\n";
      return 3;
    }
  }
  return gvla::cli::usage_error(std::cerr, "unknown subcommand " + gvla::cli::quoted_arg(name) + " (see gvla --help)");
}
