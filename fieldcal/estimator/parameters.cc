#include "fieldcal/estimator/parameters.h"

#include <algorithm>

#include <glog/logging.h>

namespace fieldcal {

int FreeEntries(MatrixForm form) {
  switch (form) {
    case MatrixForm::kFull:
      return 9;
    case MatrixForm::kUpper:
    case MatrixForm::kSymmetric:
      return 6;
    case MatrixForm::kDiagonal:
      return 3;
    case MatrixForm::kSphere:
      return 1;
  }
  return 0;
}

int EntryParameter(MatrixForm form, int row, int col) {
  if (form == MatrixForm::kFull) return 3 * row + col;
  if (form == MatrixForm::kDiagonal) return row == col ? row : -1;
  if (form == MatrixForm::kSphere) return row == col ? 0 : -1;
  if (row > col) {
    if (form == MatrixForm::kUpper) return -1;
    std::swap(row, col);  // symmetric: mirror into the upper triangle
  }
  // Upper triangle packed row by row: (0,0)(0,1)(0,2)(1,1)(1,2)(2,2).
  static constexpr int kOffset[3] = {0, 3, 5};
  return kOffset[row] + (col - row);
}

void GaugeForms(Gauge gauge, MatrixForm* mag_form, MatrixForm* acc_form) {
  switch (gauge) {
    case Gauge::kMagUpper:
      *mag_form = MatrixForm::kUpper;
      *acc_form = MatrixForm::kFull;
      return;
    case Gauge::kAccUpper:
      *mag_form = MatrixForm::kFull;
      *acc_form = MatrixForm::kUpper;
      return;
    case Gauge::kMagSymmetric:
      *mag_form = MatrixForm::kSymmetric;
      *acc_form = MatrixForm::kFull;
      return;
    case Gauge::kMagFrame:
    case Gauge::kAccFrame:
      LOG(FATAL) << "a frame gauge has no forms without its sensor models";
  }
}

namespace {

MatrixForm ModelForm(SensorModel model) {
  switch (model) {
    case SensorModel::kSymmetric:
      return MatrixForm::kSymmetric;
    case SensorModel::kDiagonal:
      return MatrixForm::kDiagonal;
    case SensorModel::kSphere:
      return MatrixForm::kSphere;
    case SensorModel::kFull:
    case SensorModel::kBias:
    case SensorModel::kFixed:
      return MatrixForm::kFull;
  }
  return MatrixForm::kFull;
}

}  // namespace

void LayoutBlocks(Gauge gauge, SensorModel mag_model, SensorModel acc_model,
                  CalibrationBlocks* blocks) {
  blocks->constant.fill(false);
  if (mag_model == SensorModel::kFull && acc_model == SensorModel::kFull) {
    GaugeForms(gauge, &blocks->mag_form, &blocks->acc_form);
    return;
  }
  blocks->mag_form = ModelForm(mag_model);
  blocks->acc_form = ModelForm(acc_model);
  const auto held = [](SensorModel m) {
    return m == SensorModel::kBias || m == SensorModel::kFixed;
  };
  blocks->constant[kMagMatrix] = held(mag_model);
  blocks->constant[kMagBias] = mag_model == SensorModel::kFixed;
  blocks->constant[kAccMatrix] = held(acc_model);
  blocks->constant[kAccBias] = acc_model == SensorModel::kFixed;
}

Gauge ModelGauge(Gauge gauge, SensorModel mag_model, SensorModel acc_model) {
  if (mag_model != SensorModel::kFull) return Gauge::kMagFrame;
  if (acc_model != SensorModel::kFull) return Gauge::kAccFrame;
  return gauge;
}

Eigen::VectorXd ParameterError(const Calibration& estimate,
                               const Calibration& truth, Gauge gauge) {
  return CalibrationBlocks::FromCalibration(ToGauge(estimate, gauge)).Pack() -
         CalibrationBlocks::FromCalibration(ToGauge(truth, gauge)).Pack();
}

namespace {

void PackMatrix(MatrixForm form, const Eigen::Matrix3d& K, double* block) {
  if (form == MatrixForm::kSphere) {
    block[0] = K.trace() / 3.0;
    return;
  }
  // The upper triangle holds every entry of the upper, symmetric and
  // diagonal forms; the full form also has the lower one.
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      const int k = EntryParameter(form, r, c);
      if (k >= 0 && (c >= r || form == MatrixForm::kFull)) block[k] = K(r, c);
    }
  }
}

void AppendMatrixNames(MatrixForm form, const std::string& prefix,
                       std::vector<std::string>* names) {
  if (form == MatrixForm::kSphere) {
    names->push_back(prefix + ".scale");
    return;
  }
  std::vector<std::string> block(FreeEntries(form));
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      const int k = EntryParameter(form, r, c);
      if (k >= 0 && block[k].empty()) {
        block[k] = prefix + ".K" + std::to_string(r) + std::to_string(c);
      }
    }
  }
  names->insert(names->end(), block.begin(), block.end());
}

}  // namespace

CalibrationBlocks CalibrationBlocks::FromCalibration(
    const Calibration& calibration) {
  CalibrationBlocks blocks;
  LayoutBlocks(calibration.gauge, calibration.mag_model, calibration.acc_model,
               &blocks);
  PackMatrix(blocks.mag_form, calibration.mag.K, blocks.mag_matrix.data());
  PackMatrix(blocks.acc_form, calibration.acc.K, blocks.acc_matrix.data());
  for (int i = 0; i < 3; ++i) {
    blocks.mag_bias[i] = calibration.mag.b[i];
    blocks.acc_bias[i] = calibration.acc.b[i];
  }
  blocks.angle[0] = calibration.angle_rad;
  return blocks;
}

Calibration CalibrationBlocks::ToCalibration(const Calibration& like) const {
  Calibration out = like;
  out.mag.K = ExpandMatrix(mag_form, mag_matrix.data());
  out.acc.K = ExpandMatrix(acc_form, acc_matrix.data());
  out.mag.b = Eigen::Vector3d(mag_bias.data());
  out.acc.b = Eigen::Vector3d(acc_bias.data());
  out.angle_rad = angle[0];
  return out;
}

int CalibrationBlocks::NumFree() const {
  const std::vector<int> sizes = Sizes();
  int n = 0;
  for (int b = 0; b < kNumBlocks; ++b) n += constant[b] ? 0 : sizes[b];
  return n;
}

std::array<int, kNumBlocks> CalibrationBlocks::FreeOffsets() const {
  const std::vector<int> sizes = Sizes();
  std::array<int, kNumBlocks> offsets;
  for (int b = 0, k = 0; b < kNumBlocks; ++b) {
    offsets[b] = constant[b] ? -1 : k;
    if (!constant[b]) k += sizes[b];
  }
  return offsets;
}

std::vector<int> CalibrationBlocks::Sizes() const {
  return {FreeEntries(mag_form), 3, FreeEntries(acc_form), 3, 1};
}

std::vector<double*> CalibrationBlocks::Pointers() {
  return {mag_matrix.data(), mag_bias.data(), acc_matrix.data(),
          acc_bias.data(), angle.data()};
}

std::vector<double*> CalibrationBlocks::FreePointers() {
  std::vector<double*> all = Pointers(), free;
  for (int b = 0; b < kNumBlocks; ++b) {
    if (!constant[b]) free.push_back(all[b]);
  }
  return free;
}

std::vector<std::string> CalibrationBlocks::BlockNames(int block) const {
  std::vector<std::string> names;
  const auto bias_names = [&](const std::string& prefix) {
    for (int i = 0; i < 3; ++i) names.push_back(prefix + ".b" + std::to_string(i));
  };
  switch (block) {
    case kMagMatrix:
      AppendMatrixNames(mag_form, "mag", &names);
      break;
    case kMagBias:
      bias_names("mag");
      break;
    case kAccMatrix:
      AppendMatrixNames(acc_form, "acc", &names);
      break;
    case kAccBias:
      bias_names("acc");
      break;
    case kAngle:
      names.push_back("angle_rad");
      break;
  }
  return names;
}

std::vector<std::string> CalibrationBlocks::Names() const {
  std::vector<std::string> names;
  for (int b = 0; b < kNumBlocks; ++b) {
    if (constant[b]) continue;
    for (std::string& name : BlockNames(b)) names.push_back(std::move(name));
  }
  return names;
}

bool CalibrationBlocks::FindFree(const std::string& name, int* block,
                                 int* index) const {
  for (int b = 0; b < kNumBlocks; ++b) {
    if (constant[b]) continue;
    const std::vector<std::string> names = BlockNames(b);
    for (size_t k = 0; k < names.size(); ++k) {
      if (names[k] == name) {
        *block = b;
        *index = static_cast<int>(k);
        return true;
      }
    }
  }
  return false;
}

Eigen::VectorXd CalibrationBlocks::Pack() const {
  CalibrationBlocks copy = *this;  // Pointers() hands out mutable pointers
  const std::vector<double*> data = copy.Pointers();
  const std::vector<int> sizes = Sizes();
  Eigen::VectorXd packed(NumFree());
  int k = 0;
  for (int b = 0; b < kNumBlocks; ++b) {
    if (constant[b]) continue;
    for (int i = 0; i < sizes[b]; ++i) packed[k++] = data[b][i];
  }
  return packed;
}

void CalibrationBlocks::Unpack(const Eigen::VectorXd& packed) {
  CHECK_EQ(packed.size(), NumFree());
  const std::vector<int> sizes = Sizes();
  std::vector<double*> data = Pointers();
  int k = 0;
  for (int b = 0; b < kNumBlocks; ++b) {
    if (constant[b]) continue;
    for (int i = 0; i < sizes[b]; ++i) data[b][i] = packed[k++];
  }
}

std::vector<int> IndicesNotIn(const std::vector<std::string>& names,
                              const std::vector<std::string>& left_out) {
  std::vector<int> kept;
  for (size_t i = 0; i < names.size(); ++i) {
    if (std::find(left_out.begin(), left_out.end(), names[i]) ==
        left_out.end()) {
      kept.push_back(static_cast<int>(i));
    }
  }
  return kept;
}

}  // namespace fieldcal
