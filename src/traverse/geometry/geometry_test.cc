// Group-law and Jacobian checks in the style of Sophus: exp(log(T)) = T,
// analytic Jacobians against central differences, random round trips with
// fixed seeds; and a Monte Carlo check of covariance propagation.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "traverse/geometry/covariance.h"
#include "traverse/geometry/rigid3.h"
#include "traverse/geometry/se3.h"
#include "traverse/geometry/trajectory.h"

namespace traverse {
namespace {

Vector6d RandomTangent(std::mt19937_64& rng, double rot_scale, double trans_scale) {
  std::normal_distribution<double> n(0.0, 1.0);
  Vector6d xi;
  for (int i = 0; i < 3; ++i) xi(i) = trans_scale * n(rng);
  for (int i = 3; i < 6; ++i) xi(i) = rot_scale * n(rng);
  return xi;
}

Rigid3d RandomPose(std::mt19937_64& rng) { return ExpSE3(RandomTangent(rng, 1.0, 3.0)); }

double PoseDistance(const Rigid3d& a, const Rigid3d& b) {
  return (a.translation - b.translation).norm() + RotationAngle(a.rotation.conjugate() * b.rotation);
}

TEST(Rigid3d, ComposeInverseAndMatrices) {
  std::mt19937_64 rng(1);
  for (int i = 0; i < 100; ++i) {
    const Rigid3d a = RandomPose(rng), b = RandomPose(rng);
    const Eigen::Vector3d p(0.3, -1.2, 2.5);
    EXPECT_LT(((a * b) * p - a * (b * p)).norm(), 1e-12);
    EXPECT_LT(PoseDistance(a * a.Inverse(), Rigid3d::Identity()), 1e-12);
    EXPECT_LT((a.ToMatrix() * b.ToMatrix() - (a * b).ToMatrix()).norm(), 1e-12);
    EXPECT_LT(PoseDistance(Rigid3d::FromMatrix(a.ToMatrix()), a), 1e-12);
  }
}

TEST(Rigid3d, RoverFromForwardCameraMapsAxes) {
  const Eigen::Matrix3d r = RoverFromForwardCameraRotation();
  EXPECT_NEAR(r.determinant(), 1.0, 1e-15);
  EXPECT_TRUE((r * Eigen::Vector3d::UnitZ()).isApprox(Eigen::Vector3d::UnitX()));   // forward
  EXPECT_TRUE((r * Eigen::Vector3d::UnitX()).isApprox(-Eigen::Vector3d::UnitY()));  // right
  EXPECT_TRUE((r * Eigen::Vector3d::UnitY()).isApprox(-Eigen::Vector3d::UnitZ()));  // down
}

TEST(So3, ExpLogRoundTripIncludingSmallAndLargeAngles) {
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (double angle : {0.0, 1e-12, 1e-7, 1e-4, 0.1, 1.0, 3.0, std::numbers::pi - 1e-6}) {
    for (int i = 0; i < 20; ++i) {
      const Eigen::Vector3d axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
      const Eigen::Vector3d phi = angle * axis;
      const Eigen::Vector3d back = LogSO3(ExpSO3(phi));
      EXPECT_LT((back - phi).norm(), 1e-9 * std::max(1.0, angle)) << "angle " << angle;
      // Against Eigen's angle-axis.
      const Eigen::Quaterniond ref(Eigen::AngleAxisd(angle, axis));
      EXPECT_LT(RotationAngle(ref.conjugate() * ExpSO3(phi)), 1e-12);
    }
  }
}

TEST(Se3, ExpLogRoundTrip) {
  std::mt19937_64 rng(3);
  for (int i = 0; i < 500; ++i) {
    const Rigid3d t = RandomPose(rng);
    EXPECT_LT(PoseDistance(ExpSE3(LogSE3(t)), t), 1e-10);
    const Vector6d xi = RandomTangent(rng, 0.5, 2.0);
    EXPECT_LT((LogSE3(ExpSE3(xi)) - xi).norm(), 1e-10);
  }
  // Tiny tangents.
  Vector6d tiny;
  tiny << 1e-9, -2e-9, 3e-9, 1e-10, 2e-10, -1e-10;
  EXPECT_LT((LogSE3(ExpSE3(tiny)) - tiny).norm(), 1e-18);
}

TEST(Se3, AdjointMovesPerturbationsAcross) {
  std::mt19937_64 rng(4);
  for (int i = 0; i < 100; ++i) {
    const Rigid3d t = RandomPose(rng);
    const Vector6d xi = RandomTangent(rng, 0.3, 1.0);
    const Rigid3d lhs = t * ExpSE3(xi) * t.Inverse();
    const Rigid3d rhs = ExpSE3(Adjoint(t) * xi);
    EXPECT_LT(PoseDistance(lhs, rhs), 1e-10);
  }
}

TEST(So3, LeftJacobianMatchesNumericDerivative) {
  std::mt19937_64 rng(5);
  const double h = 1e-6;
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3d phi = RandomTangent(rng, 1.0, 0.0).tail<3>();
    const Eigen::Quaterniond r = ExpSO3(phi);
    Eigen::Matrix3d numeric;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d d = h * Eigen::Vector3d::Unit(k);
      // ExpSO3(phi + d) * ExpSO3(phi)^-1 = ExpSO3(J_l d)
      const Eigen::Vector3d plus = LogSO3(ExpSO3(phi + d) * r.conjugate());
      const Eigen::Vector3d minus = LogSO3(ExpSO3(phi - d) * r.conjugate());
      numeric.col(k) = (plus - minus) / (2 * h);
    }
    EXPECT_LT((numeric - LeftJacobianSO3(phi)).norm(), 1e-8);
    EXPECT_LT((LeftJacobianSO3(phi) * LeftJacobianInverseSO3(phi) - Eigen::Matrix3d::Identity()).norm(), 1e-10);
  }
}

TEST(Se3, TransformPointJacobianMatchesNumericDerivative) {
  std::mt19937_64 rng(6);
  const double h = 1e-6;
  for (int i = 0; i < 50; ++i) {
    const Rigid3d t = RandomPose(rng);
    const Eigen::Vector3d p(1.0, -2.0, 0.5);
    Eigen::Matrix<double, 3, 6> numeric;
    for (int k = 0; k < 6; ++k) {
      const Vector6d d = h * Vector6d::Unit(k);
      numeric.col(k) = ((ExpSE3(d) * t) * p - (ExpSE3(-d) * t) * p) / (2 * h);
    }
    EXPECT_LT((numeric - TransformPointJacobian(t, p)).norm(), 1e-7);
  }
}

// Samples poses from the propagated inputs and compares the sample covariance
// of the output with the first-order prediction.
TEST(Covariance, ComposeAndInvertMatchMonteCarlo) {
  std::mt19937_64 rng(7);
  PoseWithCovariance a, b;
  a.pose = RandomPose(rng);
  b.pose = RandomPose(rng);
  Eigen::Matrix<double, 6, 6> la = Matrix6d::Zero(), lb = Matrix6d::Zero();
  la.diagonal() << 0.02, 0.01, 0.03, 0.004, 0.002, 0.003;
  lb.diagonal() << 0.01, 0.02, 0.01, 0.001, 0.003, 0.002;
  la(1, 0) = 0.005;
  lb(5, 2) = 0.001;
  a.covariance = la * la.transpose();
  b.covariance = lb * lb.transpose();

  const PoseWithCovariance ab = Compose(a, b);
  const PoseWithCovariance a_inv = Invert(a);
  std::normal_distribution<double> n(0.0, 1.0);
  const int kSamples = 20000;
  Matrix6d sum_ab = Matrix6d::Zero(), sum_inv = Matrix6d::Zero();
  for (int s = 0; s < kSamples; ++s) {
    Vector6d za, zb;
    for (int k = 0; k < 6; ++k) {
      za(k) = n(rng);
      zb(k) = n(rng);
    }
    const Rigid3d sa = ExpSE3(la * za) * a.pose;
    const Rigid3d sb = ExpSE3(lb * zb) * b.pose;
    const Vector6d e_ab = LogSE3((sa * sb) * ab.pose.Inverse());
    const Vector6d e_inv = LogSE3(sa.Inverse() * a_inv.pose.Inverse());
    sum_ab += e_ab * e_ab.transpose();
    sum_inv += e_inv * e_inv.transpose();
  }
  const Matrix6d mc_ab = sum_ab / kSamples, mc_inv = sum_inv / kSamples;
  // Relative Frobenius error: sampling noise is ~sqrt(2/N) ≈ 1 %, the
  // first-order truncation a few % at these noise levels.
  EXPECT_LT((mc_ab - ab.covariance).norm() / ab.covariance.norm(), 0.05);
  EXPECT_LT((mc_inv - a_inv.covariance).norm() / a_inv.covariance.norm(), 0.05);
}

TEST(Trajectory, InterpolatesWithSlerpAndLinearTranslation) {
  Trajectory traj;
  traj.Add(0.0, Rigid3d::Identity());
  const Rigid3d b(Eigen::Quaterniond(Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ())),
                  Eigen::Vector3d(2, 0, 0));
  traj.Add(2.0, b);
  const auto mid = traj.Interpolate(0.5);
  ASSERT_TRUE(mid.has_value());
  EXPECT_LT((mid->translation - Eigen::Vector3d(0.5, 0, 0)).norm(), 1e-12);
  EXPECT_NEAR(RotationAngle(mid->rotation), std::numbers::pi / 8, 1e-12);
  EXPECT_LT(PoseDistance(*traj.Interpolate(2.0), b), 1e-12);
  EXPECT_FALSE(traj.Interpolate(-0.1).has_value());
  EXPECT_FALSE(traj.Interpolate(2.1).has_value());
  EXPECT_NEAR(traj.PathLength(), 2.0, 1e-12);
}

TEST(Trajectory, InterpolationReproducesConstantTwistMotion) {
  // Poses sampled from a constant body twist; slerp+linear is exact for the
  // rotation and within the chord error for the translation.
  Vector6d twist;
  twist << 0.5, 0, 0, 0, 0, 0.1;  // forward 0.5 m/s, yaw 0.1 rad/s
  Trajectory traj;
  for (int i = 0; i <= 100; ++i) traj.Add(0.1 * i, ExpSE3(0.1 * i * twist));
  for (double t = 0.0; t < 10.0; t += 0.037) {
    const Rigid3d truth = ExpSE3(t * twist);
    const Rigid3d interp = *traj.Interpolate(t);
    EXPECT_LT(RotationAngle(truth.rotation.conjugate() * interp.rotation), 1e-12);
    EXPECT_LT((truth.translation - interp.translation).norm(), 1e-4);
  }
}

TEST(Trajectory, RelativeToFirstStartsAtIdentity) {
  std::mt19937_64 rng(8);
  Trajectory traj;
  for (int i = 0; i < 10; ++i) traj.Add(i, RandomPose(rng));
  const Trajectory rel = traj.RelativeToFirst();
  EXPECT_LT(PoseDistance(rel[0].pose, Rigid3d::Identity()), 1e-12);
  EXPECT_LT(PoseDistance(traj[0].pose * rel[7].pose, traj[7].pose), 1e-12);
}

}  // namespace
}  // namespace traverse
