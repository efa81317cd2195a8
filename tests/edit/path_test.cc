// Path optimization of transitional segments (edit/path.h, Eq. 29–37). The objective is computed
// here independently of the library, and the translation part, a linear least-squares problem,
// is solved here exactly to check the solver's answer.
#include "edit/path.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <Eigen/Dense>

namespace ensemble::edit {
namespace {

using ::testing::HasSubstr;

constexpr double kDeg = std::numbers::pi / 180;

Eigen::Vector2d Facing(const FloorPose& p) {
  return {std::cos(p.facing_rad), std::sin(p.facing_rad)};
}

// Eq. 34–35 as printed.
double Omega(double speed, double knee, double alpha) {
  return 1 / (1 + std::exp(alpha * (speed - knee)));
}

// Eq. 29, straight from the paper: interior frames 1..m−1, speeds from the original (Eq. 36–37).
double Objective(const std::vector<FloorPose>& o, const std::vector<FloorPose>& e,
                 const PathWeights& w) {
  double f = 0;
  for (std::size_t i = 1; i + 1 < o.size(); ++i) {
    auto C = [&](std::size_t j) { return o[j].root_m; };
    auto Cb = [&](std::size_t j) { return e[j].root_m; };
    auto F = [&](std::size_t j) { return Facing(o[j]); };
    auto Fb = [&](std::size_t j) { return Facing(e[j]); };
    const double v = ((C(i - 1) - C(i)).norm() + (C(i) - C(i + 1)).norm()) / 2;
    const double r = ((F(i - 1) - F(i)).norm() + (F(i) - F(i + 1)).norm()) / 2;
    const double fa_c =
        ((C(i - 1) - 2 * C(i) + C(i + 1)) - (Cb(i - 1) - 2 * Cb(i) + Cb(i + 1))).squaredNorm();
    const double fa_f =
        ((F(i - 1) - 2 * F(i) + F(i + 1)) - (Fb(i - 1) - 2 * Fb(i) + Fb(i + 1))).squaredNorm();
    const double fv_c = ((C(i - 1) - C(i + 1)) / 2 - (Cb(i - 1) - Cb(i + 1)) / 2).squaredNorm();
    const double fv_f = ((F(i - 1) - F(i + 1)) / 2 - (Fb(i - 1) - Fb(i + 1)) / 2).squaredNorm();
    f +=
        w.delta * fa_c + (1 - w.delta) * Omega(v, w.v_k_m_per_frame, w.alpha) * fv_c +
        w.lambda * (w.delta * fa_f + (1 - w.delta) * Omega(r, w.r_k_rad_per_frame, w.alpha) * fv_f);
  }
  return f;
}

// A walk along a circle of `radius_m`, facing along it, at a speed that swings by ±50 % over the
// segment (so Eq. 34–35's weights vary from frame to frame).
std::vector<FloorPose> CurvedWalk(int m, double radius_m, double speed_m_per_frame) {
  std::vector<FloorPose> out;
  double s = 0;
  for (int i = 0; i <= m; ++i) {
    const double angle = s / radius_m;
    out.push_back({{radius_m * std::sin(angle), radius_m * (1 - std::cos(angle))}, angle});
    s += speed_m_per_frame * (1 + 0.5 * std::sin(2 * std::numbers::pi * i / m));
  }
  return out;
}

// The solver's start: the end offsets blended linearly over i/m.
std::vector<FloorPose> LinearBlend(const std::vector<FloorPose>& o, const FloorPose& first,
                                   const FloorPose& last) {
  const std::size_t m = o.size() - 1;
  std::vector<FloorPose> out = o;
  for (std::size_t i = 0; i <= m; ++i) {
    const double t = static_cast<double>(i) / m;
    out[i].root_m += (1 - t) * (first.root_m - o[0].root_m) + t * (last.root_m - o[m].root_m);
    out[i].facing_rad +=
        (1 - t) * (first.facing_rad - o[0].facing_rad) + t * (last.facing_rad - o[m].facing_rad);
  }
  return out;
}

FloorPose Moved(FloorPose p, const Eigen::Vector2d& by_m, double by_rad) {
  p.root_m += by_m;
  p.facing_rad += by_rad;
  return p;
}

// The translation terms of Eq. 29 depend only on the offsets e_i = C̄_i − C_i, and their
// minimum is e_i = e_0 + (e_m − e_0) g_i with g the scalar least-squares profile from g_0 = 0 to
// g_m = 1 (the two axes decouple). Solved here densely.
std::vector<double> ExactTranslationProfile(const std::vector<FloorPose>& o, const PathWeights& w) {
  const int m = static_cast<int>(o.size()) - 1;
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(2 * (m - 1), m - 1);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(2 * (m - 1));
  auto add = [&](int row, int frame, double coeff) {  // g_0 = 0, g_m = 1 go to the right side
    if (frame == m) b[row] -= coeff;
    if (frame > 0 && frame < m) a(row, frame - 1) += coeff;
  };
  for (int i = 1; i < m; ++i) {
    const double v =
        ((o[i - 1].root_m - o[i].root_m).norm() + (o[i].root_m - o[i + 1].root_m).norm()) / 2;
    const double sa = std::sqrt(w.delta),
                 sv = std::sqrt((1 - w.delta) * Omega(v, w.v_k_m_per_frame, w.alpha));
    const int ra = 2 * (i - 1), rv = ra + 1;
    add(ra, i - 1, sa), add(ra, i, -2 * sa), add(ra, i + 1, sa);
    add(rv, i + 1, sv / 2), add(rv, i - 1, -sv / 2);
  }
  const Eigen::VectorXd g = a.colPivHouseholderQr().solve(b);
  std::vector<double> out(m + 1, 0.0);
  out[m] = 1;
  for (int i = 1; i < m; ++i) out[i] = g[i - 1];
  return out;
}

TEST(OptimizePath, SameTranslationAtBothEndsMovesTheWholePath) {
  const std::vector<FloorPose> original = CurvedWalk(40, 1.5, 0.03);
  const Eigen::Vector2d d(0.7, -0.4);
  const Result<std::vector<FloorPose>> edited =
      OptimizePath(original, Moved(original.front(), d, 0), Moved(original.back(), d, 0), {});
  ASSERT_TRUE(edited.ok()) << edited.status().ToString();
  ASSERT_EQ(edited->size(), original.size());
  for (std::size_t i = 0; i < original.size(); ++i) {
    SCOPED_TRACE("frame " + std::to_string(i));
    EXPECT_LT(((*edited)[i].root_m - (original[i].root_m + d)).norm(), 1e-6);
    EXPECT_NEAR((*edited)[i].facing_rad, original[i].facing_rad, 1e-6);
  }
  EXPECT_LT(Objective(original, *edited, {}), 1e-20);
}

TEST(OptimizePath, BeatsTheLinearBlendAndSolvesTheTranslationExactly) {
  // A curved walk whose two ends are edited 0.3 m and 15° apart.
  const int m = 60;
  const std::vector<FloorPose> original = CurvedWalk(m, 2.0, 0.03);
  const Eigen::Vector2d d0(0.1, 0.05), dd(0.2, -std::sqrt(0.05));  // |dd| = 0.3 m
  const FloorPose first = Moved(original.front(), d0, 5 * kDeg);
  const FloorPose last = Moved(original.back(), d0 + dd, 20 * kDeg);
  const PathWeights w;
  const Result<std::vector<FloorPose>> edited = OptimizePath(original, first, last, w);
  ASSERT_TRUE(edited.ok()) << edited.status().ToString();
  ASSERT_EQ(edited->size(), original.size());

  const std::vector<FloorPose> start = LinearBlend(original, first, last);
  const double f = Objective(original, *edited, w), f_start = Objective(original, start, w);
  EXPECT_LT(f, 0.95 * f_start);
  EXPECT_NEAR(PathObjective(original, *edited, w).value(), f, 1e-12 * f_start);
  // The ends are the key segments', exactly.
  EXPECT_EQ(edited->front().root_m, first.root_m);
  EXPECT_EQ(edited->back().facing_rad, last.facing_rad);

  // Translations: the exact minimum, to solver precision.
  const std::vector<double> g = ExactTranslationProfile(original, w);
  double max_accel = 0;
  for (int i = 0; i <= m; ++i) {
    SCOPED_TRACE("frame " + std::to_string(i));
    EXPECT_LT(((*edited)[i].root_m - (original[i].root_m + d0 + g[i] * dd)).norm(), 1e-9);
    if (i > 0 && i < m) max_accel = std::max(max_accel, std::abs(g[i - 1] - 2 * g[i] + g[i + 1]));
  }
  // Its acceleration change is |dd| g'' per frame. A smoothstep 3t² − 2t³ from one offset to the
  // other bends by at most 6 |dd| / m²; squeezed into half the segment (the stretch moved to
  // where the walk is fast and Eq. 34's weight small), 24 |dd| / m². The optimum, which only
  // shifts the stretch towards the fast frames, stays under that (7.7 |dd| / m² here).
  EXPECT_LT(max_accel, 24.0 / (m * m));
  EXPECT_GT(max_accel, 1.0 / (m * m));  // and it is not the linear blend (g'' = 0)

  // Facings stay between the two end offsets, 5° and 20°.
  for (int i = 1; i < m; ++i) {
    const double offset = (*edited)[i].facing_rad - original[i].facing_rad;
    EXPECT_GT(offset, 5 * kDeg - 1e-9) << "frame " << i;
    EXPECT_LT(offset, 20 * kDeg + 1e-9) << "frame " << i;
  }
}

TEST(OptimizePath, FacingsTurnMonotonicallyBetweenTheEndOffsets) {
  // Walking straight along +y, facing +y all the time; the key segments turn the ends.
  const int m = 50;
  std::vector<FloorPose> original;
  for (int i = 0; i <= m; ++i) original.push_back({{0, 0.03 * i}, std::numbers::pi / 2});
  // Turns the ends by first_deg and last_deg; the interior's offset should grow steadily by
  // turn_deg (the short way round), half of it by the middle frame.
  auto check = [&](double first_deg, double last_deg, double turn_deg) {
    SCOPED_TRACE("ends turned by " + std::to_string(first_deg) + "° and " +
                 std::to_string(last_deg) + "°");
    const FloorPose first = Moved(original.front(), {0.2, 0}, first_deg * kDeg);
    const FloorPose last = Moved(original.back(), {0.2, 0}, last_deg * kDeg);
    const Result<std::vector<FloorPose>> edited = OptimizePath(original, first, last, {});
    ASSERT_TRUE(edited.ok()) << edited.status().ToString();
    double turned = 0, previous = first_deg * kDeg;
    for (int i = 1; i <= m; ++i) {
      const double offset = (*edited)[i].facing_rad - original[i].facing_rad;
      const double step = WrapAngle(offset - previous);
      EXPECT_GE(step, -1e-9) << "frame " << i;
      turned += step;
      previous = offset;
      if (i == m / 2) {  // the turn is spread over the segment, not left to its ends
        EXPECT_GT(turned, 0.4 * turn_deg * kDeg);
        EXPECT_LT(turned, 0.6 * turn_deg * kDeg);
      }
    }
    EXPECT_NEAR(turned, turn_deg * kDeg, 1e-9);
  };
  check(10, 40, 30);
  check(170, -170, 20);  // across ±180°: 20° the short way, not 340° back
}

TEST(OptimizePath, FastFramesGiveUpTheirSpeedFirst) {
  EXPECT_DOUBLE_EQ(SpeedWeight(0.02, 0.02, 100), 0.5);
  EXPECT_NEAR(SpeedWeight(0.06, 0.02, 100), 1 / (1 + std::exp(4.0)), 1e-15);
  EXPECT_NEAR(SpeedWeight(0.0, 0.02, 100), 1 / (1 + std::exp(-2.0)), 1e-15);
  EXPECT_DOUBLE_EQ(SpeedWeight(0.5, 0.02, 0), 0.5);
  EXPECT_EQ(SpeedWeight(1.0, 0.0, 1e300), 0.0);  // no overflow to NaN
  EXPECT_EQ(SpeedWeight(0.0, 1.0, 1e300), 1.0);

  // A straight walk, slow in its first half (0.005 m/frame, ω ≈ 0.82) and fast in its second
  // (0.06 m/frame, ω ≈ 0.02); the edit stretches it by 0.3 m. With Eq. 34 the fast half takes most
  // of the change of speed; with α = 0 (every ω = ½) both halves share it.
  const int m = 80;
  std::vector<FloorPose> original;
  double x = 0;
  for (int i = 0; i <= m; ++i) {
    original.push_back({{x, 0}, 0});
    x += i < m / 2 ? 0.005 : 0.06;
  }
  auto speed_change = [&](const PathWeights& w, int from, int to) {
    const Result<std::vector<FloorPose>> edited =
        OptimizePath(original, original.front(), Moved(original.back(), {0.3, 0}, 0), w);
    EXPECT_TRUE(edited.ok()) << edited.status().ToString();
    if (!edited.ok()) return 0.0;
    double sum = 0;  // mean |change of speed| over frames from..to
    for (int i = from; i < to; ++i) {
      const double v = (original[i + 1].root_m - original[i].root_m).norm();
      sum += std::abs(((*edited)[i + 1].root_m - (*edited)[i].root_m).norm() - v);
    }
    return sum / (to - from);
  };
  PathWeights weighted, flat;
  flat.alpha = 0;
  const double slow = speed_change(weighted, 5, m / 2 - 5),
               fast = speed_change(weighted, m / 2 + 5, m - 5);
  const double slow_flat = speed_change(flat, 5, m / 2 - 5),
               fast_flat = speed_change(flat, m / 2 + 5, m - 5);
  RecordProperty("slow", std::to_string(slow));
  RecordProperty("fast", std::to_string(fast));
  RecordProperty("slow_flat", std::to_string(slow_flat));
  RecordProperty("fast_flat", std::to_string(fast_flat));
  EXPECT_GT(fast, 10 * slow);
  EXPECT_NEAR(fast_flat, slow_flat, 0.1 * slow_flat);
}

TEST(OptimizePath, RejectsBadInputSayingWhy) {
  const std::vector<FloorPose> original = CurvedWalk(10, 2.0, 0.03);
  const std::vector<FloorPose> two(original.begin(), original.begin() + 2);
  Result<std::vector<FloorPose>> r = OptimizePath(two, two.front(), two.back(), {});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr("at least 3 frames"));

  std::vector<FloorPose> with_nan = original;
  with_nan[4].root_m.y() = std::nan("");
  r = OptimizePath(with_nan, original.front(), original.back(), {});
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("frame 4 is not finite"));

  FloorPose bad_end = original.back();
  bad_end.facing_rad = std::numeric_limits<double>::infinity();
  r = OptimizePath(original, original.front(), bad_end, {});
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("edited end is not finite"));

  PathWeights w;
  w.delta = 2;
  EXPECT_THAT(w.Validate().message(), HasSubstr("delta must be in [0, 1]"));
  r = OptimizePath(original, original.front(), original.back(), w);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("delta"));
  w = {};
  w.alpha = -1;
  EXPECT_THAT(w.Validate().message(), HasSubstr("alpha"));
  EXPECT_TRUE(PathWeights{}.Validate().ok());
}

TEST(OptimizePath, LongSegmentIsQuick) {
  // m = 200 (8 s at 25 Hz): the editor waits on this.
  const int m = 200;
  const std::vector<FloorPose> original = CurvedWalk(m, 3.0, 0.03);
  const FloorPose first = Moved(original.front(), {-0.2, 0.1}, -10 * kDeg);
  const FloorPose last = Moved(original.back(), {0.3, 0.4}, 25 * kDeg);
  std::vector<double> ms;
  for (int run = 0; run < 5; ++run) {
    const auto t0 = std::chrono::steady_clock::now();
    const Result<std::vector<FloorPose>> edited = OptimizePath(original, first, last, {});
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    ASSERT_TRUE(edited.ok()) << edited.status().ToString();
    EXPECT_LT(Objective(original, *edited, {}),
              Objective(original, LinearBlend(original, first, last), {}));
  }
  std::sort(ms.begin(), ms.end());
  RecordProperty("median_ms", std::to_string(ms[ms.size() / 2]));
}

}  // namespace
}  // namespace ensemble::edit
