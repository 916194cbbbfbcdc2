#pragma once
// `sph bench`: standard cases stepped a fixed number of times with no output, timed per phase.
// What it prints is what docs/performance.md quotes.
#include <cstdint>
#include <filesystem>
#include <iosfwd>
#include <string>
#include <vector>

namespace sph::bench {

struct Options {
  std::vector<std::string> cases;  // empty: all
  std::int64_t particles = 0;      // target particle count; 0: each case's default
  int steps = 20;                  // timed steps (after one untimed step)
  bool json = false;
  std::vector<std::string> sets;     // extra scene overrides for every case, KEY=VALUE
  std::filesystem::path source_dir;  // fallback for scenes/
};

std::vector<std::string> case_names();

// Runs the cases and prints a table (or JSON). Throws std::invalid_argument for an unknown case.
int run(const Options& options, std::ostream& out);

}  // namespace sph::bench
