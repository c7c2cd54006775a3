#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

#include "lidarmap/posegraph.hpp"
#include "lidarmap/se2.hpp"

using namespace lidarmap;

namespace {

Vec3 relative(const Vec3& a, const Vec3& b) { return Pose2(a).inverse().compose(Pose2(b)).vector(); }
Vec3 compose(const Vec3& a, const Vec3& b) { return Pose2(a).compose(Pose2(b)).vector(); }

// A 4 x 4 m square driven `laps` times counter-clockwise from (0, 0) heading +x, sampled
// at `n` equally spaced poses; the heading is that of the side a pose lies on.
std::vector<Vec3> square_truth(int n, int laps) {
  const double side = 4.0, perimeter = 4 * side, step = laps * perimeter / n;
  const Vec2 corners[4] = {{0, 0}, {side, 0}, {side, side}, {0, side}};
  std::vector<Vec3> out;
  for (int k = 0; k < n; ++k) {
    const double s = std::fmod(k * step, perimeter);
    const int edge = std::min(3, static_cast<int>(s / side));
    const double heading = edge * M_PI / 2;
    const Vec2 p = corners[edge] + (s - edge * side) * Vec2(std::cos(heading), std::sin(heading));
    out.emplace_back(p[0], p[1], wrap_angle(heading));
  }
  return out;
}

struct SquareScenario {
  std::vector<Vec3> truth, odometry_chain;
  PoseGraph graph;
  std::vector<std::size_t> loop_edges;
  std::vector<bool> loop_wrong;  // per loop edge: displaced by 2 m
};

struct Sigmas {
  double sxy = 0.005, sth = 0.01;  // odometry, per edge: m, rad
  double lxy = 0.002, lth = 0.001;  // loop closures: m, rad
};

// Odometry edges between consecutive poses and loop-closure edges from every pose to each
// pose of an earlier lap within 0.13 m on the same side, with Gaussian noise of the given
// sigmas (and the matching information). `wrong_fraction` of the loop edges are displaced by 2 m.
// With `drop_wrong` those are left out instead (what a perfect outlier rejection would keep).
SquareScenario square_scenario(unsigned seed, double wrong_fraction, EdgeKernel loop_kernel, double loop_scale,
                               bool drop_wrong = false, const Sigmas& sigmas = {}) {
  const double sxy = sigmas.sxy, sth = sigmas.sth, lxy = sigmas.lxy, lth = sigmas.lth;
  SquareScenario sc;
  sc.truth = square_truth(200, 3);
  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const Mat3 odo_info = Vec3(1 / (sxy * sxy), 1 / (sxy * sxy), 1 / (sth * sth)).asDiagonal();
  const Mat3 loop_info = Vec3(1 / (lxy * lxy), 1 / (lxy * lxy), 1 / (lth * lth)).asDiagonal();
  sc.odometry_chain.push_back(sc.truth[0]);
  sc.graph.add_node(sc.truth[0]);
  for (std::size_t k = 0; k + 1 < sc.truth.size(); ++k) {
    const Vec3 z = relative(sc.truth[k], sc.truth[k + 1]) + Vec3(sxy * gauss(rng), sxy * gauss(rng), sth * gauss(rng));
    sc.odometry_chain.push_back(compose(sc.odometry_chain.back(), z));
    sc.graph.add_node(sc.odometry_chain.back());
    sc.graph.add_edge(k, k + 1, z, odo_info);
  }
  for (std::size_t k = 0; k < sc.truth.size(); ++k)
    for (std::size_t m = 0; m + 30 < k; ++m) {
      if ((sc.truth[k].head<2>() - sc.truth[m].head<2>()).norm() > 0.13) continue;
      if (std::abs(wrap_angle(sc.truth[k][2] - sc.truth[m][2])) > 0.1) continue;
      Vec3 z = relative(sc.truth[m], sc.truth[k]) + Vec3(lxy * gauss(rng), lxy * gauss(rng), lth * gauss(rng));
      const double draw = uni(rng), a = 2 * M_PI * uni(rng);  // drawn always: same noise whatever the fraction
      if (draw < wrong_fraction) {
        if (drop_wrong) continue;
        z.head<2>() += 2.0 * Vec2(std::cos(a), std::sin(a));
      }
      sc.loop_edges.push_back(sc.graph.add_edge(m, k, z, loop_info, loop_kernel, loop_scale));
      sc.loop_wrong.push_back(draw < wrong_fraction);
    }
  return sc;
}

Poses3 to_rows(const std::vector<Vec3>& v) {
  Poses3 out(static_cast<Eigen::Index>(v.size()), 3);
  for (std::size_t k = 0; k < v.size(); ++k) out.row(static_cast<Eigen::Index>(k)) = v[k].transpose();
  return out;
}

double max_position_error(const Poses3& poses, const Poses3& reference) {
  return (poses.leftCols<2>() - reference.leftCols<2>()).rowwise().norm().maxCoeff();
}
double max_position_error(const Poses3& poses, const std::vector<Vec3>& truth) {
  return max_position_error(poses, to_rows(truth));
}

void expect_non_increasing(const std::vector<double>& h) {
  for (std::size_t k = 1; k < h.size(); ++k) EXPECT_LE(h[k], h[k - 1]) << "at iteration " << k;
}

}  // namespace

TEST(PoseGraph, ErrorIsTheRelativePoseInTheMeasurementFrame) {
  const Vec3 xi(1.0, -2.0, 0.7), xj(0.4, 0.5, -2.9), z(0.3, -0.1, 2.8);
  const Vec3 e = edge_error(xi, xj, z);
  const Vec3 expected = relative(z, relative(xi, xj));  // t2v(Z^-1 X_i^-1 X_j)
  EXPECT_NEAR(e[0], expected[0], 1e-12);
  EXPECT_NEAR(e[1], expected[1], 1e-12);
  EXPECT_NEAR(e[2], expected[2], 1e-12);
  EXPECT_TRUE(edge_error(xi, xj, relative(xi, xj)).isZero(1e-12));
}

TEST(PoseGraph, JacobianMatchesCentralDifferences) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  const double h = 1e-6;
  for (int trial = 0; trial < 100; ++trial) {
    const Vec3 xi(u(rng), u(rng), u(rng)), xj(u(rng), u(rng), u(rng)), z(u(rng), u(rng), u(rng));
    const Mat36 J = edge_jacobian(xi, xj, z);
    Mat36 Jn;
    for (int c = 0; c < 6; ++c) {
      Vec3 ai = xi, bi = xi, aj = xj, bj = xj;
      if (c < 3) {
        ai[c] += h;
        bi[c] -= h;
      } else {
        aj[c - 3] += h;
        bj[c - 3] -= h;
      }
      Vec3 d = edge_error(ai, aj, z) - edge_error(bi, bj, z);
      d[2] = wrap_angle(d[2]);
      Jn.col(c) = d / (2 * h);
    }
    EXPECT_LT((J - Jn).cwiseAbs().maxCoeff(), 1e-7) << "J=\n" << J << "\nfinite differences=\n" << Jn;
  }
}

TEST(PoseGraph, KernelsMatchTheirDefinitionAndDerivative) {
  for (EdgeKernel k : {EdgeKernel::None, EdgeKernel::Huber, EdgeKernel::Cauchy, EdgeKernel::Dcs})
    for (double s : {0.1, 0.9, 1.5, 4.0, 50.0}) {
      const double scale = 1.2, h = 1e-6;
      const KernelValue v = apply_kernel(k, scale, s);
      const double d = (apply_kernel(k, scale, s + h).rho - apply_kernel(k, scale, s - h).rho) / (2 * h);
      EXPECT_NEAR(v.weight, d, 1e-7);
      EXPECT_LE(v.rho, s + 1e-12);  // a kernel never costs more than the plain chi2
      if (k != EdgeKernel::Cauchy && s <= scale * scale) {
        EXPECT_DOUBLE_EQ(v.rho, s);  // ... and equals it near zero
      }
    }
  // DCS scales the information by s_ij^2 = (2 Phi / (Phi + chi2))^2 (Agarwal et al.).
  EXPECT_NEAR(apply_kernel(EdgeKernel::Dcs, 1.0, 3.0).weight, 0.25, 1e-15);
  EXPECT_NEAR(apply_kernel(EdgeKernel::Cauchy, 2.0, 4.0).rho, 4.0 * std::log(2.0), 1e-15);
}

TEST(PoseGraph, SquareDrivenThreeTimesIsRecoveredFromNoisyOdometry) {
  SquareScenario sc = square_scenario(3, 0.0, EdgeKernel::None, 1.0);
  ASSERT_GT(sc.loop_edges.size(), 100u);
  const double odometry_error = max_position_error(to_rows(sc.odometry_chain), sc.truth);
  const PoseGraphResult r = sc.graph.optimize();
  const double error = max_position_error(sc.graph.poses(), sc.truth);
  std::printf("square: %zu nodes, %zu edges, odometry max error %.3f m, optimised %.4f m, %d iterations, chi2 %.1f -> %.1f\n",
              sc.graph.num_nodes(), sc.graph.num_edges(), odometry_error, error, r.iterations, r.initial_chi2,
              r.final_chi2);
  EXPECT_GT(odometry_error, 0.5);
  EXPECT_LT(error, 0.05);  // the loop closures' own noise (2 mm, 1 mrad) over levers of up to 5.7 m
  EXPECT_TRUE(r.converged);
  expect_non_increasing(r.cost_history);
  // At the optimum chi2 follows a chi2 distribution with 3 (edges - free nodes) degrees of freedom.
  const double dof = 3.0 * (sc.graph.num_edges() - (sc.graph.num_nodes() - 1));
  EXPECT_NEAR(r.final_chi2 / dof, 1.0, 0.25);
  ASSERT_EQ(r.edge_chi2.size(), sc.graph.num_edges());
  double sum = 0.0;
  for (double c : r.edge_chi2) sum += c;
  EXPECT_NEAR(sum, r.final_chi2, 1e-9 * r.final_chi2);
  EXPECT_NEAR(sc.graph.chi2(), r.final_chi2, 1e-9 * r.final_chi2);
  EXPECT_TRUE(sc.graph.pose(0).isApprox(sc.truth[0]));  // node 0 is fixed by default
}

TEST(PoseGraph, SingleLoopSpreadsTheMisclosureEvenly) {
  // Eight poses around a 2 x 2 m square, exact headings (heavy angle information), the
  // translations of the eight edges (seven odometry, one closing the loop) off by known
  // offsets. With equal isotropic information the optimum corrects every world-frame
  // increment by the same -c/8, c the sum of the measured increments (the misclosure).
  const int n = 8;
  std::vector<Vec3> truth;
  for (int k = 0; k < n; ++k) {
    const int side = k / 2;
    const double heading = side * M_PI / 2;
    const Vec2 corner[4] = {{0, 0}, {2, 0}, {2, 2}, {0, 2}};
    const Vec2 p = corner[side] + (k % 2) * Vec2(std::cos(heading), std::sin(heading));
    truth.emplace_back(p[0], p[1], wrap_angle(heading));
  }
  const Mat3 info = Vec3(1.0, 1.0, 1e8).asDiagonal();
  PoseGraph g;
  std::vector<Vec2> world_increment(n);
  Vec2 c = Vec2::Zero();
  std::mt19937 rng(2);
  std::normal_distribution<double> gauss(0.0, 0.05);
  for (int k = 0; k < n; ++k) g.add_node(truth[static_cast<std::size_t>(k)] + Vec3(0.1 * k, -0.05 * k, 0.0));
  for (int k = 0; k < n; ++k) {
    const Vec3& a = truth[static_cast<std::size_t>(k)];
    const Vec3& b = truth[static_cast<std::size_t>((k + 1) % n)];
    Vec3 z = relative(a, b);
    z.head<2>() += Vec2(gauss(rng), gauss(rng));
    g.add_edge(static_cast<std::size_t>(k), static_cast<std::size_t>((k + 1) % n), z, info);
    world_increment[static_cast<std::size_t>(k)] = Pose2(a).rotation() * z.head<2>();
    c += world_increment[static_cast<std::size_t>(k)];
  }
  const PoseGraphResult r = g.optimize();
  EXPECT_TRUE(r.converged);
  Vec2 expected = truth[0].head<2>();
  for (int k = 1; k < n; ++k) {
    expected += world_increment[static_cast<std::size_t>(k - 1)] - c / n;
    EXPECT_NEAR(g.pose(static_cast<std::size_t>(k))[0], expected[0], 1e-6) << "node " << k;
    EXPECT_NEAR(g.pose(static_cast<std::size_t>(k))[1], expected[1], 1e-6) << "node " << k;
    EXPECT_NEAR(wrap_angle(g.pose(static_cast<std::size_t>(k))[2] - truth[static_cast<std::size_t>(k)][2]), 0.0, 1e-6);
  }
  // The minimum chi2 is |c|^2 / n: the misclosure shared by n unit-information edges.
  EXPECT_NEAR(r.final_chi2, c.squaredNorm() / n, 1e-9);
}

TEST(PoseGraph, RobustKernelResistsWrongLoopClosures) {
  // The same noise with 10 % of the loop closures displaced by 2 m, and without them: with
  // a kernel on the loop closures the result is that of the graph without the wrong ones.
  SquareScenario clean = square_scenario(3, 0.1, EdgeKernel::None, 1.0, /*drop_wrong=*/true);
  clean.graph.optimize();
  SquareScenario plain = square_scenario(3, 0.1, EdgeKernel::None, 1.0);
  const PoseGraphResult rp = plain.graph.optimize();
  const double ep = max_position_error(plain.graph.poses(), plain.truth);
  EXPECT_GT(ep, 0.5);
  expect_non_increasing(rp.cost_history);
  for (EdgeKernel kernel : {EdgeKernel::Dcs, EdgeKernel::Cauchy}) {
    SquareScenario robust = square_scenario(3, 0.1, kernel, 10.0);
    const PoseGraphResult rr = robust.graph.optimize();
    const double er = max_position_error(robust.graph.poses(), robust.truth);
    const double from_clean = max_position_error(robust.graph.poses(), clean.graph.poses());
    std::printf("wrong loops (kernel %d): non-robust max error %.3f m, robust %.4f m, %.4f m from the solution without them, "
                "%d iterations\n", static_cast<int>(kernel), ep, er, from_clean, rr.iterations);
    EXPECT_TRUE(rr.converged);
    EXPECT_LT(er, 0.05);
    // A wrong edge keeps a pull of weight ~ k^2/chi2 under Cauchy, ~ 4 k^4/chi2^2 under DCS.
    EXPECT_LT(from_clean, kernel == EdgeKernel::Dcs ? 5e-4 : 5e-3);
    expect_non_increasing(rr.cost_history);
    // The final chi2 of each loop edge tells the wrong ones from the others.
    std::size_t wrong = 0;
    for (std::size_t k = 0; k < robust.loop_edges.size(); ++k) {
      const double c = rr.edge_chi2[robust.loop_edges[k]];
      if (robust.loop_wrong[k]) {
        ++wrong;
        EXPECT_GT(c, 1e4) << "wrong loop edge " << k;
      } else {
        EXPECT_LT(c, 30.0) << "loop edge " << k;
      }
    }
    EXPECT_GE(wrong, 8u);
  }
}

TEST(PoseGraph, FixedNodesDoNotMove) {
  SquareScenario sc = square_scenario(4, 0.0, EdgeKernel::None, 1.0);
  sc.graph.fix(0, false);
  sc.graph.fix(50);
  const Vec3 before = sc.graph.pose(50);
  sc.graph.optimize();
  EXPECT_EQ(sc.graph.pose(50), before);
  EXPECT_FALSE(sc.graph.is_fixed(0));
}

TEST(PoseGraph, BatchEdgesEqualOneByOne) {
  PoseGraph a, b;
  Poses3 nodes(4, 3);
  nodes << 0, 0, 0, 1, 0, 0.1, 2, 0.1, 0.2, 2.1, 1.0, 1.6;
  a.add_nodes(nodes);
  for (int k = 0; k < 4; ++k) b.add_node(nodes.row(k).transpose());
  IndexVector i(3), j(3);
  i << 0, 1, 0;
  j << 1, 2, 3;
  Poses3 z(3, 3);
  z << 1, 0, 0.1, 1, 0, 0.1, 2, 1, 1.5;
  Informations info(3, 9);
  for (int k = 0; k < 3; ++k) {
    Eigen::Matrix<double, 3, 3, Eigen::RowMajor> m = Mat3::Identity() * (k + 1);
    m(0, 1) = m(1, 0) = 0.2;
    info.row(k) = Eigen::Map<Eigen::Matrix<double, 1, 9>>(m.data());
    b.add_edge(static_cast<std::size_t>(i[k]), static_cast<std::size_t>(j[k]), z.row(k).transpose(), m,
               EdgeKernel::Huber, 2.0);
  }
  EXPECT_EQ(a.add_edges(i, j, z, info, EdgeKernel::Huber, 2.0), 0u);
  const PoseGraphResult ra = a.optimize(), rb = b.optimize();
  EXPECT_EQ(a.poses(), b.poses());
  EXPECT_EQ(ra.cost_history, rb.cost_history);
}

TEST(PoseGraph, BadInputThrows) {
  PoseGraph g;
  const double nan = std::nan("");
  EXPECT_THROW(g.add_node(Vec3(0, nan, 0)), std::invalid_argument);
  g.add_node(Vec3::Zero());
  g.add_node(Vec3(1, 0, 0));
  const Mat3 I = Mat3::Identity();
  EXPECT_THROW(g.add_edge(0, 2, Vec3(1, 0, 0), I), std::invalid_argument);  // unknown node
  EXPECT_THROW(g.add_edge(1, 1, Vec3(1, 0, 0), I), std::invalid_argument);  // i == j
  EXPECT_THROW(g.add_edge(0, 1, Vec3(1, nan, 0), I), std::invalid_argument);
  Mat3 asym = I;
  asym(0, 1) = 0.5;
  EXPECT_THROW(g.add_edge(0, 1, Vec3(1, 0, 0), asym), std::invalid_argument);
  EXPECT_THROW(g.add_edge(0, 1, Vec3(1, 0, 0), Vec3(1, -1, 1).asDiagonal().toDenseMatrix()), std::invalid_argument);
  EXPECT_THROW(g.add_edge(0, 1, Vec3(1, 0, 0), Mat3::Zero()), std::invalid_argument);
  EXPECT_THROW(g.add_edge(0, 1, Vec3(1, 0, 0), I * nan), std::invalid_argument);
  EXPECT_THROW(g.add_edge(0, 1, Vec3(1, 0, 0), I, EdgeKernel::Huber, 0.0), std::invalid_argument);
  EXPECT_THROW(parse_edge_kernel("tukey"), std::invalid_argument);
  EXPECT_THROW(g.fix(5), std::invalid_argument);
  EXPECT_THROW(g.set_pose(1, Vec3(0, 0, nan)), std::invalid_argument);
  try {
    g.add_edge(0, 7, Vec3(1, 0, 0), I);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("j = 7"), std::string::npos) << e.what();
  }
  // A batch with one bad row adds nothing, and the message names the row.
  IndexVector i(2), j(2);
  i << 0, 1;
  j << 1, 1;
  Poses3 z = Poses3::Zero(2, 3);
  Informations info(2, 9);
  info.row(0) << 1, 0, 0, 0, 1, 0, 0, 0, 1;
  info.row(1) = info.row(0);
  try {
    g.add_edges(i, j, z, info);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("edge row 1"), std::string::npos) << e.what();
  }
  EXPECT_EQ(g.num_edges(), 0u);
  EXPECT_THROW(g.add_edges(i, IndexVector::Zero(1), z, info), std::invalid_argument);  // lengths differ
  // A node not linked to a fixed node leaves H singular: refused.
  g.add_edge(0, 1, Vec3(1, 0, 0), I);
  g.add_node(Vec3(5, 0, 0));
  EXPECT_THROW(g.optimize(), std::invalid_argument);
  g.fix(2);
  PoseGraphOptions o;
  o.lambda_initial = 0.0;
  EXPECT_THROW(g.optimize(o), std::invalid_argument);
  o = PoseGraphOptions{};
  o.max_iterations = -1;
  EXPECT_THROW(g.optimize(o), std::invalid_argument);
  EXPECT_NO_THROW(g.optimize());
}
