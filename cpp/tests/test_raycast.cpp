#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

#include "lidarmap/raycast.hpp"

using namespace lidarmap;

namespace {
// The boundary of an axis-aligned box [-hx, hx] x [-hy, hy] as four segments.
Segments box(double hx, double hy) {
  Segments s(4, 4);
  s << -hx, -hy, hx, -hy,  //
      hx, -hy, hx, hy,     //
      hx, hy, -hx, hy,     //
      -hx, hy, -hx, -hy;
  return s;
}

// A regular n-gon of circumradius rc centred at c, vertex 0 at angle 0.
Segments polygon(const Vec2& c, double rc, int n) {
  Segments s(n, 4);
  for (int k = 0; k < n; ++k) {
    const double a0 = 2 * M_PI * k / n, a1 = 2 * M_PI * (k + 1) / n;
    s.row(k) << c.x() + rc * std::cos(a0), c.y() + rc * std::sin(a0), c.x() + rc * std::cos(a1),
        c.y() + rc * std::sin(a1);
  }
  return s;
}

Segments random_segments(int n, std::mt19937& rng) {
  std::uniform_real_distribution<double> pos(-10, 10), len(0.05, 3.0), ang(-M_PI, M_PI);
  Segments s(n, 4);
  for (int i = 0; i < n; ++i) {
    const double x = pos(rng), y = pos(rng), l = len(rng), a = ang(rng);
    // Every third segment axis-aligned, as walls usually are.
    const double aa = (i % 3 == 0) ? std::round(a / (M_PI / 2)) * (M_PI / 2) : a;
    s.row(i) << x, y, x + l * std::cos(aa), y + l * std::sin(aa);
  }
  return s;
}
}  // namespace

TEST(RayCast, InsideBoxMatchesAnalyticDistance) {
  const Segments s = box(1.0, 0.5);
  const RayCaster caster(s);
  for (int k = 0; k < 720; ++k) {
    const double a = -M_PI + 2 * M_PI * (k + 0.3) / 720;
    const double expected = std::min(1.0 / std::abs(std::cos(a)), 0.5 / std::abs(std::sin(a)));
    const RayHit h = caster.cast(Vec2::Zero(), a, 10.0);
    ASSERT_NEAR(h.range, expected, 1e-12) << "angle " << a;
    ASSERT_GE(h.segment, 0);
  }
  // Along the axes: the walls straight ahead, and the segment index says which wall.
  EXPECT_DOUBLE_EQ(caster.cast(Vec2::Zero(), 0.0, 10).range, 1.0);
  EXPECT_EQ(caster.cast(Vec2::Zero(), 0.0, 10).segment, 1);
  EXPECT_NEAR(caster.cast(Vec2::Zero(), M_PI / 2, 10).range, 0.5, 1e-15);
  EXPECT_EQ(caster.cast(Vec2::Zero(), M_PI / 2, 10).segment, 2);
  EXPECT_NEAR(caster.cast(Vec2(0.25, 0.0), M_PI, 10).range, 1.25, 1e-15);
}

TEST(RayCast, PolygonApothem) {
  // From the centre of a regular n-gon the distance at angle a is the apothem over the
  // cosine of a's offset from the nearest side's normal.
  const int n = 24;
  const double rc = 0.7;
  const Vec2 c(3.0, -2.0);
  const RayCaster caster(polygon(c, rc, n), 0.1);
  const double apothem = rc * std::cos(M_PI / n), half = M_PI / n;
  for (int k = 0; k < 1000; ++k) {
    const double a = 2 * M_PI * (k + 0.5) / 1000;
    const double offset = std::fmod(a, 2 * half) - half;
    ASSERT_NEAR(caster.cast(c, a, 5.0).range, apothem / std::cos(offset), 1e-12);
  }
}

TEST(RayCast, MaxRangeAndMisses) {
  const RayCaster caster(box(1.0, 1.0));
  EXPECT_TRUE(std::isinf(caster.cast(Vec2::Zero(), 0.3, 0.9).range));
  EXPECT_EQ(caster.cast(Vec2::Zero(), 0.3, 0.9).segment, -1);
  EXPECT_NEAR(caster.cast(Vec2::Zero(), 0.0, 1.0).range, 1.0, 1e-15);  // exactly at the limit
  // From outside, pointing away from the world, and from outside towards it.
  EXPECT_EQ(caster.cast(Vec2(5, 0), 0.0, 100).segment, -1);
  EXPECT_NEAR(caster.cast(Vec2(5, 0), M_PI, 100).range, 4.0, 1e-12);
  EXPECT_EQ(caster.cast(Vec2(5, 5), M_PI / 2, 100).segment, -1);
  // An empty world never hits.
  const RayCaster empty(Segments(0, 4));
  EXPECT_TRUE(std::isinf(empty.cast(Vec2::Zero(), 1.0, 10).range));
}

TEST(RayCast, GridEqualsBruteForce) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> pos(-12, 12), ang(-M_PI, M_PI), range(0.5, 30);
  for (int trial = 0; trial < 4; ++trial) {
    const Segments s = random_segments(300, rng);
    const double cell = trial == 0 ? 0.0 : 0.25 * trial;  // automatic and several sizes
    const RayCaster caster(s, cell);
    for (int k = 0; k < 4000; ++k) {
      const Vec2 o(pos(rng), pos(rng));
      // Some rays along the axes, to exercise the traversal's degenerate steps.
      const double a = (k % 10 == 0) ? (k % 4) * M_PI / 2 : ang(rng);
      const double r = range(rng);
      const RayHit g = caster.cast(o, a, r), b = cast_brute_force(s, o, a, r);
      ASSERT_EQ(g.segment, b.segment) << "trial " << trial << " ray " << k;
      if (b.segment >= 0) {
        ASSERT_EQ(g.range, b.range);
      }
    }
  }
}

TEST(RayCast, SharedVertexIsHit) {
  // A ray straight through the corner of two joined segments must hit one of them.
  Segments s(2, 4);
  s << 1, -1, 1, 0,  //
      1, 0, 1, 1;
  const RayCaster caster(s);
  const RayHit h = caster.cast(Vec2::Zero(), 0.0, 5.0);
  EXPECT_NEAR(h.range, 1.0, 1e-15);
  EXPECT_EQ(h.segment, 0);  // tie goes to the lower index
  // Diagonal through a box corner.
  const RayCaster b(box(1, 1));
  EXPECT_NEAR(b.cast(Vec2::Zero(), M_PI / 4, 5.0).range, std::sqrt(2.0), 1e-12);
}

TEST(RayCast, CastManyMatchesCast) {
  std::mt19937 rng(3);
  const Segments s = random_segments(50, rng);
  const RayCaster caster(s);
  std::uniform_real_distribution<double> pos(-10, 10), ang(-M_PI, M_PI);
  const int n = 500;
  Points2 o(n, 2);
  Eigen::VectorXd a(n), r(n);
  Eigen::Matrix<std::int32_t, Eigen::Dynamic, 1> idx(n);
  for (int i = 0; i < n; ++i) {
    o.row(i) << pos(rng), pos(rng);
    a[i] = ang(rng);
  }
  caster.cast_many(o, a, 8.0, r, idx);
  for (int i = 0; i < n; ++i) {
    const RayHit h = caster.cast(o.row(i).transpose(), a[i], 8.0);
    EXPECT_EQ(idx[i], h.segment);
    if (h.segment >= 0) {
      EXPECT_EQ(r[i], h.range);
    } else {
      EXPECT_TRUE(std::isinf(r[i]));
    }
  }
}

TEST(RayCast, BadInputThrows) {
  Segments bad(1, 4);
  bad << 0, 0, NAN, 1;
  EXPECT_THROW(RayCaster{bad}, std::invalid_argument);
  Segments zero(1, 4);
  zero << 1, 1, 1, 1;
  EXPECT_THROW(RayCaster{zero}, std::invalid_argument);
  EXPECT_THROW(RayCaster(box(1, 1), -0.1), std::invalid_argument);
  const RayCaster caster(box(1, 1));
  EXPECT_THROW(caster.cast(Vec2(NAN, 0), 0.0, 1.0), std::invalid_argument);
  EXPECT_THROW(caster.cast(Vec2::Zero(), INFINITY, 1.0), std::invalid_argument);
  EXPECT_THROW(caster.cast(Vec2::Zero(), 0.0, -1.0), std::invalid_argument);
  EXPECT_THROW(caster.cast(Vec2::Zero(), 0.0, NAN), std::invalid_argument);
  Points2 o(2, 2);
  o.setZero();
  Eigen::VectorXd a(3), r(2);
  Eigen::Matrix<std::int32_t, Eigen::Dynamic, 1> idx(2);
  a.setZero();
  EXPECT_THROW(caster.cast_many(o, a, 1.0, r, idx), std::invalid_argument);
}
