#pragma once
// Synthetic scans for the tests: a rectangular room with a pillar, sampled by a 360 degree
// sensor at a pose, optional Gaussian range noise.
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "lidarmap/se2.hpp"
#include "lidarmap/types.hpp"

namespace lidarmap::synth {

struct Segment {
  Vec2 a, b;
};

inline std::vector<Segment> room() {
  // 2.4 m x 1.6 m room, an L-shaped nook and a box, so that ICP is well constrained.
  std::vector<Vec2> poly = {{-1.2, -0.8}, {1.2, -0.8}, {1.2, 0.3}, {0.9, 0.3}, {0.9, 0.8}, {-1.2, 0.8}};
  std::vector<Segment> s;
  for (std::size_t i = 0; i < poly.size(); ++i) s.push_back({poly[i], poly[(i + 1) % poly.size()]});
  const Vec2 c(-0.5, 0.2);
  const double h = 0.1;
  s.push_back({c + Vec2(-h, -h), c + Vec2(h, -h)});
  s.push_back({c + Vec2(h, -h), c + Vec2(h, h)});
  s.push_back({c + Vec2(h, h), c + Vec2(-h, h)});
  s.push_back({c + Vec2(-h, h), c + Vec2(-h, -h)});
  return s;
}

inline double cast(const std::vector<Segment>& segs, const Vec2& o, double phi) {
  const Vec2 d(std::cos(phi), std::sin(phi));
  double best = std::numeric_limits<double>::infinity();
  for (const auto& s : segs) {
    const Vec2 e = s.b - s.a;
    const double den = d.x() * e.y() - d.y() * e.x();
    if (std::abs(den) < 1e-15) continue;
    const Vec2 w = s.a - o;
    const double t = (w.x() * e.y() - w.y() * e.x()) / den;
    const double u = (w.x() * d.y() - w.y() * d.x()) / den;
    if (t > 0 && u >= 0 && u <= 1) best = std::min(best, t);
  }
  return best;
}

/// Points in the sensor frame of `pose`, n beams over 360 degrees.
inline Points2 scan(const Pose2& pose, int n, double noise, std::mt19937& rng, double phase = 0.0) {
  const auto segs = room();
  std::normal_distribution<double> g(0.0, noise > 0 ? noise : 1.0);
  Points2 p(n, 2);
  int m = 0;
  for (int i = 0; i < n; ++i) {
    const double a = phase + 2 * M_PI * i / n;
    double r = cast(segs, pose.translation(), pose.theta + a);
    if (!std::isfinite(r)) continue;
    if (noise > 0) r += g(rng);
    p(m, 0) = r * std::cos(a);
    p(m, 1) = r * std::sin(a);
    ++m;
  }
  p.conservativeResize(m, 2);
  return p;
}

}  // namespace lidarmap::synth
