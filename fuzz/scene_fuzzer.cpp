// libFuzzer target for the scene parser and the checks behind it: any bytes in, and the only
// acceptable outcomes are a parsed scene or a clear error (SceneError, or another exception the
// command turns into exit code 2). Crashes, hangs, leaks and undefined behaviour are findings.
// Build and run: make fuzz (FUZZ_SECONDS=600); crashing inputs go to fuzz/regressions/.
#include <cmath>
#include <cstdint>
#include <exception>
#include <string>

#include "sph/scene/dispatch.hpp"
#include "sph/scene/params.hpp"
#include "sph/scene/scene.hpp"
#include "sph/scene/setup.hpp"

namespace {

// Only scenes small enough to set up in a few milliseconds go on to make_setup.
bool small(const sph::Scene& s) {
  const auto setup = s.string("scene.setup");
  if (setup == "toy_star") return s.integer("star.particles") <= 2000;
  if (setup == "particles") return true;
  if (setup == "collision") {
    std::int64_t n = 0;
    for (auto k : s.integers("collision.particles")) n += k;
    return n <= 2000 && s.integer("collision.relax_steps") <= 20;
  }
  if (setup == "water") {
    const auto tank = s.reals("water.tank");
    const double dp = s.real("water.dp");
    double cells = 1.0;
    for (double L : tank) cells *= L / dp + 16.0;
    return std::isfinite(cells) && cells <= 2e4;
  }
  return false;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    sph::Scene scene = sph::Scene::parse(text, "fuzz.toml");
    for (const auto& spec : sph::scene_parameters())
      if (scene.has(spec.key)) (void)scene.text(spec.key);
    if (!small(scene)) return 0;
    sph::with_dimension(static_cast<int>(scene.integer("scene.dimension")), [&](auto dim) {
      auto setup = sph::make_setup<decltype(dim)::value>(scene);
      return static_cast<int>(setup.sim->particles().size());
    });
  } catch (const std::exception&) {
    // A clear error: what the command prints before exiting with code 2.
  }
  return 0;
}
