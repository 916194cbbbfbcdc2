// The pieces `sph validate` computes its metrics with: the CSV reader, interpolation, the
// least-squares fits and the first peak; and the shipped reference data it reads.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <string>

#include "sph/scene/scene.hpp"
#include "sph/validate/validate.hpp"

namespace {

using namespace sph::validate;

std::string error_of(const auto& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(ValidateTable, SkipsCommentsAndReadsColumnsByName) {
  const auto t = Table::parse(
      "# a source note, with, commas\n"
      "time, front ,P1\n"
      "\n"
      "0,1.5,-2e3\n"
      "# a comment between rows\n"
      "0.5,2.25,inf\r\n",
      "probes.csv");
  EXPECT_EQ(t.names(), (std::vector<std::string>{"time", "front", "P1"}));
  EXPECT_EQ(t.rows(), 2u);
  EXPECT_TRUE(t.has("front"));
  EXPECT_FALSE(t.has("back"));
  EXPECT_EQ(t.column("front"), (std::vector<double>{1.5, 2.25}));
  EXPECT_EQ(t.column("P1")[0], -2000.0);
  EXPECT_TRUE(std::isinf(t.column("P1")[1]));
}

TEST(ValidateTable, ErrorsNameTheFileTheColumnAndTheLine) {
  const auto t = Table::parse("time,front\n0,1\n0.1,x\n", "run/probes.csv");
  const auto missing = error_of([&] { t.column("bottom"); });
  EXPECT_NE(missing.find("run/probes.csv"), std::string::npos) << missing;
  EXPECT_NE(missing.find("no column 'bottom'"), std::string::npos) << missing;
  EXPECT_NE(missing.find("columns: time, front"), std::string::npos) << missing;
  const auto bad = error_of([&] { t.column("front"); });
  EXPECT_NE(bad.find("run/probes.csv:3"), std::string::npos) << bad;
  EXPECT_NE(bad.find("'x' is not a number"), std::string::npos) << bad;
  const auto ragged = error_of([] { Table::parse("a,b\n1,2,3\n", "r.csv"); });
  EXPECT_NE(ragged.find("r.csv:2: expected 2 cells"), std::string::npos) << ragged;
  const auto absent = error_of([] { Table::read("/nonexistent/summary.csv"); });
  EXPECT_NE(absent.find("cannot read /nonexistent/summary.csv"), std::string::npos) << absent;
}

TEST(ValidateTable, LooksUpSummaryValues) {
  const auto t =
      Table::parse("metric,value\nsteps,400\nstatus,ok\nfluid_outside_tank,0\n", "summary.csv");
  EXPECT_EQ(t.lookup("metric", "steps", "value"), 400.0);
  EXPECT_EQ(t.lookup("metric", "fluid_outside_tank", "value"), 0.0);
  EXPECT_NE(error_of([&] { t.lookup("metric", "status", "value"); }).find("not a number"),
            std::string::npos);
  EXPECT_NE(error_of([&] { t.lookup("metric", "speed", "value"); }).find("no row"),
            std::string::npos);
}

TEST(ValidateReference, ShippedFilesHaveTheColumnsTheCasesRead) {
  const std::string dir = std::string(SPH_SOURCE_DIR) + "/data/reference/";
  const auto mm = Table::read(dir + "martin_moyce_n2eq2_front_table.csv");
  EXPECT_EQ(mm.column("T").front(), 0.0);
  EXPECT_EQ(mm.column("Z").front(), 1.0);
  const auto pf = Table::read(dir + "poiseuille_morris1997_analytic.csv");
  // The centreline value at t = 0.045 s, as the file gives it.
  EXPECT_DOUBLE_EQ(interpolate(pf.column("y"), pf.column("t_0.045"), 5e-4), 8.469141e-06);
  const auto sp = Table::read(dir + "spheric_test2_kleefsman_exp_10ms.csv");
  for (const auto* c : {"t_s", "H1_m", "H2_m", "H3_m", "H4_m", "P1_Pa"})
    EXPECT_TRUE(sp.has(c)) << c;
  EXPECT_GT(sp.column("t_s").back(), 2.0);
}

TEST(ValidateMaths, InterpolatesLinearlyInsideTheRangeOnly) {
  const std::vector<double> x{0.0, 1.0, 3.0}, y{1.0, 3.0, -1.0};
  EXPECT_DOUBLE_EQ(interpolate(x, y, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(interpolate(x, y, 0.25), 1.5);
  EXPECT_DOUBLE_EQ(interpolate(x, y, 1.0), 3.0);
  EXPECT_DOUBLE_EQ(interpolate(x, y, 2.0), 1.0);
  EXPECT_DOUBLE_EQ(interpolate(x, y, 3.0), -1.0);
  EXPECT_TRUE(std::isnan(interpolate(x, y, -0.1)));
  EXPECT_TRUE(std::isnan(interpolate(x, y, 3.1)));
  EXPECT_TRUE(std::isnan(interpolate({}, {}, 0.0)));
}

TEST(ValidateMaths, FitsLinesAndDecayRates) {
  const auto line = fit_line({0.0, 1.0, 2.0, 3.0}, {1.0, 3.1, 4.9, 7.0});
  EXPECT_NEAR(line.slope, 1.98, 1e-12);  // by hand: sum dx dy / sum dx^2 = 9.9 / 5
  EXPECT_NEAR(line.intercept, 1.03, 1e-12);
  EXPECT_TRUE(std::isnan(fit_line({1.0, 1.0}, {0.0, 2.0}).slope));
  EXPECT_TRUE(std::isnan(fit_line({1.0}, {0.0}).slope));
  // exp(-0.79 t) sampled from 0 to 2; the fit over [0.05, 1] sees only those rows, and a later
  // non-positive value (outside the fit) does not matter.
  std::vector<double> t, v;
  for (int i = 0; i <= 200; ++i)
    t.push_back(i / 100.0), v.push_back(3.0 * std::exp(-0.79 * t.back()));
  v.back() = 0.0;
  const auto fit = fit_log(t, v, 0.05, 1.0);
  EXPECT_NEAR(-fit.slope, 0.79, 1e-12);
  EXPECT_NEAR(std::exp(fit.intercept), 3.0, 1e-12);
  EXPECT_EQ(fit.points, 96u);
}

TEST(ValidateMaths, FirstPeakIsTheImpactNotTheLargestLaterValue) {
  // Noise, an impact peaking at t = 0.42, then a larger but later rise from t = 1.5.
  std::vector<double> t, p;
  for (int i = 0; i <= 200; ++i) {
    const double ti = i / 100.0;
    t.push_back(ti);
    p.push_back(ti < 0.4   ? 10.0 * std::sin(50 * ti)
                : ti < 1.5 ? 3000.0 + 5000.0 * std::exp(-100.0 * std::abs(ti - 0.42))
                           : 9000.0);
  }
  EXPECT_NEAR(first_peak_time(t, p, 1.4, 0.1), 0.42, 1e-12);
  EXPECT_NEAR(first_peak_time(t, p, 2.0, 0.1), 0.42, 1e-12);
  EXPECT_TRUE(std::isnan(first_peak_time(t, std::vector<double>(t.size(), -1.0), 2.0, 0.1)));
}

TEST(ValidateMaths, BestShiftFindsHowFarAheadACurveIs) {
  // A front Z = 1 + T^2 / 2 run 0.15 ahead of the reference points (which it reaches earlier).
  std::vector<double> T, Z, ref_T, ref_Z;
  for (int i = 0; i <= 300; ++i)
    T.push_back(i / 100.0), Z.push_back(1.0 + 0.5 * std::pow(i / 100.0 + 0.15, 2));
  for (int i = 10; i <= 25; ++i)
    ref_T.push_back(i / 10.0), ref_Z.push_back(1.0 + 0.5 * std::pow(i / 10.0, 2));
  const Shift s = best_shift(T, Z, ref_T, ref_Z, 1.0, 2.5, 0.5, 0.01);
  EXPECT_NEAR(s.shift, 0.15, 1e-9);
  EXPECT_LT(s.error, 1e-3);  // linear interpolation of the curve only
  // Without the shift: the largest relative difference over the points (exact values; the
  // curve's interpolation error is below 1e-4).
  const Shift none = best_shift(T, Z, ref_T, ref_Z, 1.0, 2.5, 0.0, 0.01);
  double expected = 0.0;
  for (double t : ref_T)
    expected =
        std::max(expected, (1.0 + 0.5 * (t + 0.15) * (t + 0.15)) / (1.0 + 0.5 * t * t) - 1.0);
  EXPECT_EQ(none.shift, 0.0);
  EXPECT_NEAR(none.error, expected, 1e-4);
  // No reference point in range: NaN.
  EXPECT_TRUE(std::isnan(best_shift(T, Z, ref_T, ref_Z, 5.0, 6.0, 0.5, 0.01).error));
}

TEST(ValidateMaths, HarmonicFitRecoversAmplitudePhaseAndMean) {
  // eta = 0.3 + 0.02 cos(w t - 0.7) + a second harmonic, which the fit at w must ignore.
  const double w = 2.0 * std::numbers::pi;
  std::vector<double> t, eta;
  for (int i = 0; i <= 2000; ++i) {
    t.push_back(i * 0.005);
    eta.push_back(0.3 + 0.02 * std::cos(w * t.back() - 0.7) + 0.004 * std::cos(2 * w * t.back()));
  }
  // The window holds 6 periods and one sample more, through which the second harmonic leaks by
  // about its amplitude over the sample count (0.004 / 1201 = 3e-6).
  const auto h = fit_harmonic(t, eta, w, 2.0, 8.0);
  EXPECT_NEAR(std::abs(h.z), 0.02, 1e-5);
  EXPECT_NEAR(std::arg(h.z), 0.7, 1e-3);  // Re(z e^{-iwt}) = |z| cos(w t - arg z)
  EXPECT_NEAR(h.mean, 0.3, 1e-5);
  // Without the second harmonic the fit is exact.
  for (std::size_t i = 0; i < t.size(); ++i) eta[i] -= 0.004 * std::cos(2 * w * t[i]);
  const auto exact = fit_harmonic(t, eta, w, 2.0, 8.0);
  EXPECT_NEAR(std::abs(exact.z - std::polar(0.02, 0.7)), 0.0, 1e-12);
  EXPECT_NEAR(exact.mean, 0.3, 1e-12);
  EXPECT_EQ(h.points, 1201u);
  EXPECT_TRUE(std::isnan(fit_harmonic(t, eta, w, 20.0, 30.0).z.real()));
}

TEST(ValidateMaths, WaveSplitSeparatesIncidentAndReflectedWavesAndFindsK) {
  // Gauges over 1.5 wavelengths: an incident wave of amplitude 0.025 and a reflected one of
  // 0.004 (reflection 0.16) at k = 4.57; the fit with k free finds k, both amplitudes and phases.
  const double k = 4.57;
  const std::complex<double> in = std::polar(0.025, 0.4), out = std::polar(0.004, -2.0);
  std::vector<double> x;
  std::vector<std::complex<double>> z;
  for (int j = 0; j < 11; ++j) {
    x.push_back(1.1 + 0.2 * j);
    z.push_back(in * std::polar(1.0, k * x.back()) + out * std::polar(1.0, -k * x.back()));
  }
  const auto fixed = split_waves(x, z, k);
  EXPECT_NEAR(std::abs(fixed.incident - in), 0.0, 1e-12);
  EXPECT_NEAR(std::abs(fixed.reflected - out), 0.0, 1e-12);
  EXPECT_NEAR(fixed.reflection(), 0.16, 1e-10);
  const auto free = fit_waves(x, z, 0.5 * k, 1.5 * k);
  EXPECT_NEAR(free.k, k, 1e-6);
  EXPECT_NEAR(free.reflection(), 0.16, 1e-5);
  // With the wrong k the split is poor: a large residual.
  EXPECT_GT(split_waves(x, z, 1.2 * k).residual, 1e3 * free.residual + 1e-8);
}

TEST(ValidateMaths, SurgeFrontIsTheWatersEdge) {
  // Martin & Moyce's column at rest, a = 0.05715 at a/10: the outermost particle's centre is at
  // a - dp/2, the water's edge at a, so Z = 1 at T = 0 (as in the experiment), and T runs as
  // t sqrt(2g/a).
  const double a = 0.05715, dp = a / 10.0, g = 9.81;
  const sph::Scene scene = sph::Scene::parse(
      fmt::format("[scene]\ndimension = 2\nsetup = \"water\"\n[water]\ndp = {}\ntank = [0.2286, "
                  "0.1429]\nfluid = [[0.0, 0.0, {}, 0.1143]]\n[eos]\ntype = \"tait\"\n[forces]\n"
                  "gravity = [0.0, -9.81]\n",
                  dp, a),
      "column.toml");
  const Table probes = Table::parse(
      fmt::format("time,front\n0,{}\n0.01,{}\n", a - 0.5 * dp, 1.5 * a - 0.5 * dp), "probes.csv");
  const Front f = surge_front(probes, scene);
  ASSERT_EQ(f.Z.size(), 2u);
  EXPECT_NEAR(f.Z[0], 1.0, 1e-12);
  EXPECT_NEAR(f.Z[1], 1.5, 1e-12);
  EXPECT_NEAR(f.T[1], 0.01 * std::sqrt(2.0 * g / a), 1e-12);
}

TEST(ValidateCases, ListsEveryCase) {
  const auto names = case_names();
  for (const auto* c : {"toy_star_case2", "hydrostatic_2d", "poiseuille_2d", "dam_break_2d",
                        "dam_break_two_phase_2d", "taylor_green_2d", "wave_tank_2d",
                        "rayleigh_taylor_2d", "droplet_2d", "sod_1d", "sod_3d", "dam_break_3d"})
    EXPECT_NE(std::find(names.begin(), names.end(), c), names.end()) << c;
}

}  // namespace
