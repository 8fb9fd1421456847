// TRIAD and the fit of the two constant frame rotations used to compare an
// attitude with motion capture.
#include "fieldcal/estimator/attitude.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

namespace fieldcal {
namespace {

constexpr double kTolerance = 1e-9;

Eigen::Matrix3d RandomRotation(std::mt19937_64* rng) {
  std::normal_distribution<double> normal;
  return Eigen::Quaterniond(normal(*rng), normal(*rng), normal(*rng),
                            normal(*rng))
      .normalized()
      .toRotationMatrix();
}

TEST(Triad, RecoversTheAttitudeOfNoiseFreeVectors) {
  std::mt19937_64 rng(1);
  // World: up = +z, the field north (+x) and down.
  const Eigen::Vector3d up(0, 0, 9.81), field(20, 0, -40);
  for (int k = 0; k < 20; ++k) {
    const Eigen::Matrix3d R = RandomRotation(&rng);  // sensor -> world
    Eigen::Matrix3d estimate;
    ASSERT_TRUE(Triad(R.transpose() * up, R.transpose() * field, &estimate));
    EXPECT_LT((estimate - R).norm(), kTolerance);
  }
  Eigen::Matrix3d unused;
  EXPECT_FALSE(Triad(up, 2 * up, &unused)) << "parallel vectors";
}

TEST(AlignFrames, FindsBothConstantRotations) {
  std::mt19937_64 rng(2);
  const Eigen::Matrix3d W = RandomRotation(&rng), C = RandomRotation(&rng);
  std::vector<Eigen::Matrix3d> reference, estimate;
  for (int k = 0; k < 50; ++k) {
    estimate.push_back(RandomRotation(&rng));
    reference.push_back(W * estimate.back() * C);
  }
  const FrameAlignment a = AlignFrames(reference, estimate);
  EXPECT_LT((a.world - W).norm(), 1e-6);
  EXPECT_LT((a.body - C).norm(), 1e-6);
  for (double e : a.error_deg) EXPECT_LT(e, 1e-4);
}

TEST(NearestProperRotation, IsARotationEvenForNegativeDeterminant) {
  const Eigen::Matrix3d M = Eigen::Vector3d(1, 1, -1).asDiagonal();
  const Eigen::Matrix3d R = NearestProperRotation(M);
  EXPECT_NEAR(R.determinant(), 1.0, kTolerance);
  EXPECT_LT((R * R.transpose() - Eigen::Matrix3d::Identity()).norm(),
            kTolerance);
}

}  // namespace
}  // namespace fieldcal
