// The free parameters of a calibration under a gauge, as named Ceres
// parameter blocks.
//
// Each sensor matrix is a block whose size depends on its form: full (9
// entries, row-major), upper triangular (6: K00 K01 K02 K11 K12 K22),
// symmetric (6: the upper triangle, mirrored), diagonal (3) or sphere (1: a
// common scale). Biases are 3-blocks; the field-gravity angle is a 1-block.
// With full models, in the three rotation gauges there are always
// 6 + 3 + 9 + 3 + 1 = 22 free parameters. Restricted sensor models
// (SensorModel) shrink a matrix's form or hold blocks constant.
#pragma once

#include <array>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "fieldcal/estimator/calibration.h"

namespace fieldcal {

enum class MatrixForm { kFull, kUpper, kSymmetric, kDiagonal, kSphere };

/// Number of free entries of a matrix of this form.
int FreeEntries(MatrixForm form);

/// Index into the matrix block of entry (row, col), or -1 where the form
/// holds the entry at zero.
int EntryParameter(MatrixForm form, int row, int col);

/// 3x3 matrix from its block (T = double or a ceres::Jet).
template <typename T>
Eigen::Matrix<T, 3, 3> ExpandMatrix(MatrixForm form, const T* block) {
  Eigen::Matrix<T, 3, 3> K;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      const int k = EntryParameter(form, r, c);
      K(r, c) = k < 0 ? T(0.0) : block[k];
    }
  }
  return K;
}

/// Block order of CalibrationBlocks::Pointers().
enum BlockIndex { kMagMatrix = 0, kMagBias, kAccMatrix, kAccBias, kAngle };
constexpr int kNumBlocks = 5;

struct CalibrationBlocks {
  MatrixForm mag_form = MatrixForm::kUpper;
  MatrixForm acc_form = MatrixForm::kFull;
  /// Blocks held at their values (restricted models), in BlockIndex order.
  std::array<bool, kNumBlocks> constant{};
  std::array<double, 9> mag_matrix{};
  std::array<double, 3> mag_bias{};
  std::array<double, 9> acc_matrix{};
  std::array<double, 3> acc_bias{};
  std::array<double, 1> angle{};  ///< theta, radians

  /// Blocks for a calibration already expressed in its gauge and models
  /// (entries a restricted form does not hold are dropped).
  static CalibrationBlocks FromCalibration(const Calibration& calibration);
  /// The calibration these blocks describe (norms and gauge copied from
  /// `like`).
  Calibration ToCalibration(const Calibration& like) const;

  /// Free parameters: those of the blocks not held constant.
  int NumFree() const;
  /// Index in Pack() of each block's first parameter, -1 for a held block.
  std::array<int, kNumBlocks> FreeOffsets() const;
  /// "mag.K00", ..., "mag.b0", ..., "acc.K..", "acc.b..", "angle_rad"; a
  /// sphere's common scale is "mag.scale" / "acc.scale".
  std::vector<std::string> Names() const;
  /// Names of one block's parameters (whether held or not).
  std::vector<std::string> BlockNames(int block) const;
  /// Block and index of a free parameter by name; false if there is none.
  bool FindFree(const std::string& name, int* block, int* index) const;
  /// All free parameters in block order, and back.
  Eigen::VectorXd Pack() const;
  void Unpack(const Eigen::VectorXd& packed);

  /// Raw pointers and sizes of all five blocks, in BlockIndex order.
  std::vector<double*> Pointers();
  std::vector<int> Sizes() const;
  /// Pointers of the blocks not held constant.
  std::vector<double*> FreePointers();
};

/// Matrix forms under a rotation gauge (mag form, acc form).
void GaugeForms(Gauge gauge, MatrixForm* mag_form, MatrixForm* acc_form);

/// Matrix forms and constant blocks of a gauge and the sensors' models.
/// With both models full the gauge decides the forms; a restricted model
/// fixes the frame itself (the other sensor's matrix is then full).
void LayoutBlocks(Gauge gauge, SensorModel mag_model, SensorModel acc_model,
                  CalibrationBlocks* blocks);

/// The gauge a calibration with these models is expressed in: `gauge` for
/// two full models, else the frame of the (first) restricted sensor.
Gauge ModelGauge(Gauge gauge, SensorModel mag_model, SensorModel acc_model);

/// Estimate minus truth over the free parameters, both moved into `gauge`
/// (one of the three rotation gauges): how estimates are compared.
Eigen::VectorXd ParameterError(const Calibration& estimate,
                               const Calibration& truth, Gauge gauge);

/// The indices of `names` that `left_out` does not hold, in order: over
/// them a Gaussian's marginal is the covariance's sub-block.
std::vector<int> IndicesNotIn(const std::vector<std::string>& names,
                              const std::vector<std::string>& left_out);

}  // namespace fieldcal
