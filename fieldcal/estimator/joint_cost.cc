#include "fieldcal/estimator/joint_cost.h"

#include <algorithm>
#include <cmath>
#include <memory>

#include "fieldcal/estimator/compressed_cost.h"
#include "fieldcal/estimator/robust.h"
#include "fieldcal/residuals/dot_product.h"
#include "fieldcal/residuals/metric.h"
#include "fieldcal/residuals/vector_norm.h"

namespace fieldcal {
namespace {

// The Jacobian is chained through intermediate quantities, each stage
// differentiated with Jets only as wide as its inputs:
//  1. per evaluation and sensor: the metric M = K K^T over the matrix block;
//  2. per sample and sensor: the calibrated vector v = K u - K b over the
//     matrix block and the bias (K b once per evaluation);
//  3. per sample: a norm residual over its calibrated vector and metric;
//     the dot product in three steps: the pair's geometry over both
//     calibrated vectors, each sensor's quadratic form over its w and
//     metric, the residual over the cosine, the forms and theta;
// then chained back to the blocks through the stages.
// Slots of a sensor's stage-2 Jets: its matrix block (at most 9 entries),
// then its bias.
constexpr int kMatrixSlots = 9;
constexpr int kSensorSlots = kMatrixSlots + 3;
using MetricJet = ceres::Jet<double, kMatrixSlots>;
using VectorJet = ceres::Jet<double, kSensorSlots>;
// Stage 3: over (a 3-vector, a metric): a norm residual, a quadratic form;
// over (v_m, v_a): the pair's geometry; over (c, q_m, q_a, theta): the dot
// product.
using VectorMetricJet = ceres::Jet<double, 3 + kMetricSize>;
using GeometryJet = ceres::Jet<double, 6>;
using DotJet = ceres::Jet<double, 4>;

using SensorGradient = Eigen::Matrix<double, kSensorSlots, 1>;

// One sensor at the current parameters, computed once per evaluation.
struct SensorStage {
  SensorStage(MatrixForm form, const double* matrix, const double* bias) {
    MetricJet matrix_jets[kMatrixSlots];
    VectorJet vector_matrix[kMatrixSlots];
    const int size = FreeEntries(form);
    for (int k = 0; k < size; ++k) {
      matrix_jets[k] = MetricJet(matrix[k], k);
      vector_matrix[k] = VectorJet(matrix[k], k);
    }
    K = ExpandMatrix(form, vector_matrix);
    Eigen::Matrix<VectorJet, 3, 1> b;
    for (int i = 0; i < 3; ++i) b[i] = VectorJet(bias[i], kMatrixSlots + i);
    K_b = K * b;
    MetricJet metric_jets[kMetricSize];
    SensorMetric(ExpandMatrix(form, matrix_jets), metric_jets);
    for (int j = 0; j < kMetricSize; ++j) {
      metric[j] = metric_jets[j].a;
      metric_jacobian.row(j) = metric_jets[j].v.transpose();
    }
  }

  // v = K u - K b and its Jacobian over the sensor's slots.
  void CalibratedVector(
      const Eigen::Vector3d& raw, double* vector,
      Eigen::Matrix<double, 3, kSensorSlots>* jacobian) const {
    for (int i = 0; i < 3; ++i) {
      const VectorJet v =
          K(i, 0) * raw[0] + K(i, 1) * raw[1] + K(i, 2) * raw[2] - K_b[i];
      vector[i] = v.a;
      jacobian->row(i) = v.v.transpose();
    }
  }

  // A residual's derivatives over the sensor's slots from those over its
  // calibrated vector (3) and metric (6).
  SensorGradient Chain(
      const Eigen::Matrix<double, 3, kSensorSlots>& vector_jacobian,
      const double* d_vector, const double* d_metric) const {
    SensorGradient out = vector_jacobian.transpose() *
                         Eigen::Map<const Eigen::Vector3d>(d_vector);
    out.head<kMatrixSlots>() +=
        metric_jacobian.transpose() *
        Eigen::Map<const Eigen::Matrix<double, kMetricSize, 1>>(d_metric);
    return out;
  }

  Eigen::Matrix<VectorJet, 3, 3> K;
  Eigen::Matrix<VectorJet, 3, 1> K_b;
  double metric[kMetricSize];
  Eigen::Matrix<double, kMetricSize, kMatrixSlots> metric_jacobian;
};

// r -> sign(r) sqrt(rho(r²)); returns d(new r)/d(r).
double ApplyLoss(const ceres::LossFunction* loss, double* r) {
  if (loss == nullptr) return 1.0;
  const double s = (*r) * (*r);
  if (s == 0.0) return 1.0;
  double rho[3];
  loss->Evaluate(s, rho);
  const double robust = std::sqrt(rho[0]);
  const double factor = rho[1] * std::abs(*r) / robust;
  *r = std::copysign(robust, *r);
  return factor;
}

// Stores residual row `row` after the loss, times `scale`, with its
// derivatives over the sensors' slots (null: the residual does not depend on
// that sensor) and theta.
void StoreRow(const ceres::LossFunction* loss, double scale,
              const int* matrix_size, double residual,
              const SensorGradient* mag, const SensorGradient* acc,
              double angle, int row, double* residuals, double** jacobians) {
  const double factor = scale * ApplyLoss(loss, &residual);
  residuals[row] = scale * residual;
  if (jacobians == nullptr) return;
  const SensorGradient* sensor[2] = {mag, acc};
  for (int s = 0; s < 2; ++s) {
    const SensorGradient gradient = sensor[s] == nullptr
                                        ? SensorGradient::Zero().eval()
                                        : (factor * *sensor[s]).eval();
    double* matrix = jacobians[s == 0 ? kMagMatrix : kAccMatrix];
    double* bias = jacobians[s == 0 ? kMagBias : kAccBias];
    if (matrix != nullptr) {
      std::copy_n(gradient.data(), matrix_size[s],
                  matrix + row * matrix_size[s]);
    }
    if (bias != nullptr) {
      std::copy_n(gradient.data() + kMatrixSlots, 3, bias + row * 3);
    }
  }
  if (jacobians[kAngle] != nullptr) jacobians[kAngle][row] = factor * angle;
}

// The dot-product residual of one sample and its derivatives over both
// sensors' slots and the angle: through the geometry of the calibrated
// vectors, the quadratic forms of the metrics, then the residual.
double DotProductRow(const DotProductResidual& dot_product,
                     const SensorStage& mag_stage, const SensorStage& acc_stage,
                     const VectorMetricJet (&metric)[2][kMetricSize],
                     const DotJet& angle, const double* v_m, const double* v_a,
                     const Eigen::Matrix<double, 3, kSensorSlots>& dv_m,
                     const Eigen::Matrix<double, 3, kSensorSlots>& dv_a,
                     SensorGradient* d_mag, SensorGradient* d_acc,
                     double* d_angle) {
  GeometryJet vectors[6], geometry[DotProductGeometry::kSize];
  for (int k = 0; k < 3; ++k) {
    vectors[k] = GeometryJet(v_m[k], k);
    vectors[3 + k] = GeometryJet(v_a[k], 3 + k);
  }
  DotProductGeometry()(vectors, vectors + 3, geometry);
  VectorMetricJet form[2];
  for (int s = 0; s < 2; ++s) {
    VectorMetricJet w[3];
    for (int k = 0; k < 3; ++k) {
      w[k] = VectorMetricJet(geometry[1 + 3 * s + k].a, k);
    }
    form[s] = QuadraticForm(metric[s], w);
  }
  const DotJet cosine(geometry[0].a, 0), mag_form(form[0].a, 1),
      acc_form(form[1].a, 2);
  DotJet d;
  dot_product(&cosine, &mag_form, &acc_form, &angle, &d);
  // Back through the forms and the geometry.
  double d_metric[2][kMetricSize];
  Eigen::Matrix<double, 6, 1> d_vectors = d.v[0] * geometry[0].v;
  for (int s = 0; s < 2; ++s) {
    const double d_form = d.v[1 + s];
    for (int k = 0; k < 3; ++k) {
      d_vectors += d_form * form[s].v[k] * geometry[1 + 3 * s + k].v;
    }
    for (int j = 0; j < kMetricSize; ++j) {
      d_metric[s][j] = d_form * form[s].v[3 + j];
    }
  }
  *d_mag = mag_stage.Chain(dv_m, d_vectors.data(), d_metric[0]);
  *d_acc = acc_stage.Chain(dv_a, d_vectors.data() + 3, d_metric[1]);
  *d_angle = d.v[3];
  return d.a;
}

}  // namespace

// Samples [begin, end): the calibrated vectors are formed per sample, so a
// batch reads its columns in place.
Eigen::Matrix<double, 3, Eigen::Dynamic> NormalizedResiduals(
    const Samples3& mag, const Samples3& acc, int begin, int end,
    const Calibration& calibration, const NoiseModel& noise) {
  double mag_metric[kMetricSize], acc_metric[kMetricSize];
  SensorMetric(Eigen::Matrix3d(calibration.mag.K), mag_metric);
  SensorMetric(Eigen::Matrix3d(calibration.acc.K), acc_metric);
  const VectorNormResidual field_norm(noise.field_norm, noise.mag_sigma);
  const VectorNormResidual gravity_norm(noise.gravity_norm, noise.acc_sigma);
  const DotProductResidual dot_product(noise.mag_sigma, noise.acc_sigma);
  Eigen::Matrix<double, 3, Eigen::Dynamic> r(3, end - begin);
  for (int i = begin; i < end; ++i) {
    const Eigen::Vector3d v_m =
        calibration.mag.Apply(Eigen::Vector3d(mag.col(i)));
    const Eigen::Vector3d v_a =
        calibration.acc.Apply(Eigen::Vector3d(acc.col(i)));
    const int j = i - begin;
    field_norm(v_m.data(), mag_metric, &r(kFieldNorm, j));
    gravity_norm(v_a.data(), acc_metric, &r(kGravityNorm, j));
    double geometry[DotProductGeometry::kSize];
    DotProductGeometry()(v_m.data(), v_a.data(), geometry);
    const double mag_form = QuadraticForm(mag_metric, geometry + 1);
    const double acc_form = QuadraticForm(acc_metric, geometry + 4);
    dot_product(geometry, &mag_form, &acc_form, &calibration.angle_rad,
                &r(kDotProduct, j));
  }
  return r;
}

SampleBatchCost::SampleBatchCost(
    const Samples3& mag, const Samples3& acc, int begin, int end,
    MatrixForm mag_form, MatrixForm acc_form, const NoiseModel& noise,
    const ceres::LossFunction* loss, const ReadingUse* use,
    const Eigen::Matrix<double, 3, Eigen::Dynamic>* offsets)
    : mag_(mag),
      acc_(acc),
      begin_(begin),
      end_(end),
      mag_form_(mag_form),
      acc_form_(acc_form),
      noise_(noise),
      loss_(loss),
      use_(use),
      offsets_(offsets) {
  set_num_residuals(3 * (end - begin));
  *mutable_parameter_block_sizes() = {FreeEntries(mag_form), 3,
                                      FreeEntries(acc_form), 3, 1};
}

bool SampleBatchCost::EvaluateResiduals(double const* const* parameters,
                                        double* residuals) const {
  Calibration calibration;
  calibration.mag.K = ExpandMatrix(mag_form_, parameters[kMagMatrix]);
  calibration.mag.b = Eigen::Vector3d(parameters[kMagBias]);
  calibration.acc.K = ExpandMatrix(acc_form_, parameters[kAccMatrix]);
  calibration.acc.b = Eigen::Vector3d(parameters[kAccBias]);
  calibration.angle_rad = parameters[kAngle][0];
  const Eigen::Matrix<double, 3, Eigen::Dynamic> r =
      NormalizedResiduals(mag_, acc_, begin_, end_, calibration, noise_);
  for (int j = 0; j < r.cols(); ++j) {
    for (int f = 0; f < 3; ++f) {
      const bool used = Uses(static_cast<ResidualFamily>(f), begin_ + j);
      double value =
          used ? r(f, j) - Offset(static_cast<ResidualFamily>(f), begin_ + j)
               : 0.0;
      ApplyLoss(loss_, &value);
      residuals[3 * j + f] = noise_.family_scale[f] * value;
    }
  }
  return r.allFinite();
}

bool SampleBatchCost::Evaluate(double const* const* parameters,
                               double* residuals, double** jacobians) const {
  if (jacobians == nullptr) return EvaluateResiduals(parameters, residuals);

  const SensorStage mag_stage(mag_form_, parameters[kMagMatrix],
                              parameters[kMagBias]);
  const SensorStage acc_stage(acc_form_, parameters[kAccMatrix],
                              parameters[kAccBias]);
  const VectorNormResidual field_norm(noise_.field_norm, noise_.mag_sigma);
  const VectorNormResidual gravity_norm(noise_.gravity_norm, noise_.acc_sigma);
  const DotProductResidual dot_product(noise_.mag_sigma, noise_.acc_sigma);
  // Stage-3 Jets of the metrics and of theta are the same for every sample.
  VectorMetricJet metric[2][kMetricSize];
  for (int j = 0; j < kMetricSize; ++j) {
    metric[0][j] = VectorMetricJet(mag_stage.metric[j], 3 + j);
    metric[1][j] = VectorMetricJet(acc_stage.metric[j], 3 + j);
  }
  const DotJet angle(parameters[kAngle][0], 3);
  const int matrix_size[2] = {FreeEntries(mag_form_), FreeEntries(acc_form_)};

  double v_m[3], v_a[3];
  Eigen::Matrix<double, 3, kSensorSlots> dv_m, dv_a;
  // A norm residual over one sensor's calibrated vector and metric, and its
  // derivatives over that sensor's slots.
  const auto norm_row =
      [](const VectorNormResidual& residual, const SensorStage& stage,
         const double* v, const Eigen::Matrix<double, 3, kSensorSlots>& dv,
         const VectorMetricJet* metric_jets, SensorGradient* gradient) {
        VectorMetricJet vector[3], r;
        for (int k = 0; k < 3; ++k) vector[k] = VectorMetricJet(v[k], k);
        residual(vector, metric_jets, &r);
        *gradient = stage.Chain(dv, r.v.data(), r.v.data() + 3);
        return r.a;
      };
  for (int i = begin_; i < end_; ++i) {
    const int row = 3 * (i - begin_);
    // A residual the sample's use leaves out is a zero row.
    const auto store = [&](ResidualFamily family, double residual,
                           const SensorGradient* d_mag,
                           const SensorGradient* d_acc, double d_angle) {
      StoreRow(loss_, noise_.family_scale[family], matrix_size, residual,
               d_mag, d_acc, d_angle, row + family, residuals, jacobians);
    };
    mag_stage.CalibratedVector(mag_.col(i), v_m, &dv_m);
    acc_stage.CalibratedVector(acc_.col(i), v_a, &dv_a);
    SensorGradient d_mag, d_acc;
    if (Uses(kFieldNorm, i)) {
      const double r =
          norm_row(field_norm, mag_stage, v_m, dv_m, metric[0], &d_mag);
      store(kFieldNorm, r - Offset(kFieldNorm, i), &d_mag, nullptr, 0.0);
    } else {
      store(kFieldNorm, 0.0, nullptr, nullptr, 0.0);
    }
    if (Uses(kGravityNorm, i)) {
      const double r =
          norm_row(gravity_norm, acc_stage, v_a, dv_a, metric[1], &d_acc);
      store(kGravityNorm, r - Offset(kGravityNorm, i), nullptr, &d_acc, 0.0);
    } else {
      store(kGravityNorm, 0.0, nullptr, nullptr, 0.0);
    }
    if (Uses(kDotProduct, i)) {
      double d_angle = 0.0;
      const double r = DotProductRow(dot_product, mag_stage, acc_stage, metric,
                                     angle, v_m, v_a, dv_m, dv_a, &d_mag,
                                     &d_acc, &d_angle);
      store(kDotProduct, r - Offset(kDotProduct, i), &d_mag, &d_acc, d_angle);
    } else {
      store(kDotProduct, 0.0, nullptr, nullptr, 0.0);
    }
  }
  for (int j = 0; j < num_residuals(); ++j) {
    if (!std::isfinite(residuals[j])) return false;
  }
  return true;
}

void AddSampleBatches(const Samples3& mag, const Samples3& acc,
                      CalibrationBlocks* blocks, const NoiseModel& noise,
                      const ceres::LossFunction* loss, const ReadingUse* use,
                      const Eigen::Matrix<double, 3, Eigen::Dynamic>* offsets,
                      ceres::Problem* problem) {
  const std::vector<double*> pointers = blocks->Pointers();
  const std::vector<int> sizes = blocks->Sizes();
  for (size_t b = 0; b < pointers.size(); ++b) {
    problem->AddParameterBlock(pointers[b], sizes[b]);
    if (blocks->constant[b]) problem->SetParameterBlockConstant(pointers[b]);
  }
  const int n = static_cast<int>(mag.cols());
  for (int begin = 0; begin < n; begin += kSamplesPerBatch) {
    problem->AddResidualBlock(
        new CompressedCost(std::make_unique<SampleBatchCost>(
            mag, acc, begin, std::min(n, begin + kSamplesPerBatch),
            blocks->mag_form, blocks->acc_form, noise, loss, use, offsets)),
        nullptr, pointers);
  }
}

Eigen::Matrix<double, 3, Eigen::Dynamic> NormalizedResiduals(
    const Samples3& mag, const Samples3& acc, const Calibration& calibration,
    const NoiseModel& noise) {
  return NormalizedResiduals(mag, acc, 0, static_cast<int>(mag.cols()),
                             calibration, noise);
}

Eigen::Matrix<double, 3, Eigen::Dynamic> ResidualOffsets(
    const Samples3& mag, const Samples3& acc, const Calibration& calibration,
    const NoiseModel& noise) {
  double mag_metric[kMetricSize], acc_metric[kMetricSize];
  SensorMetric(Eigen::Matrix3d(calibration.mag.K), mag_metric);
  SensorMetric(Eigen::Matrix3d(calibration.acc.K), acc_metric);
  const Samples3 v_m = calibration.mag.Apply(mag);
  const Samples3 v_a = calibration.acc.Apply(acc);
  const DotProductOffset dot_product(noise.mag_sigma, noise.acc_sigma);
  Eigen::Matrix<double, 3, Eigen::Dynamic> offsets(3, mag.cols());
  for (int i = 0; i < mag.cols(); ++i) {
    offsets(kFieldNorm, i) =
        VectorNormOffset(&v_m(0, i), mag_metric, noise.mag_sigma);
    offsets(kGravityNorm, i) =
        VectorNormOffset(&v_a(0, i), acc_metric, noise.acc_sigma);
    offsets(kDotProduct, i) =
        dot_product(&v_m(0, i), &v_a(0, i), mag_metric, acc_metric);
  }
  return offsets;
}

NoiseModel StartingNoise(const Samples3& mag, const Samples3& acc,
                         const Calibration& calibration,
                         const std::vector<bool>& mag_used,
                         const std::vector<bool>& acc_used) {
  constexpr double kNoiseFloor = 1e-12;
  NoiseModel noise{1.0, 1.0, calibration.field_norm, calibration.gravity_norm};
  const Eigen::Matrix<double, 3, Eigen::Dynamic> r =
      NormalizedResiduals(mag, acc, calibration, noise);
  const auto spread = [&](ResidualFamily family, const std::vector<bool>& used,
                          const Samples3& raw) {
    std::vector<double> kept;
    for (int i = 0; i < r.cols(); ++i) {
      if ((used.empty() || used[i]) && std::isfinite(r(family, i))) {
        kept.push_back(r(family, i));
      }
    }
    if (kept.empty()) return 1.0;
    const double floor =
        kNoiseFloor * std::sqrt(raw.squaredNorm() / raw.cols());
    return std::max(floor, MadSigma(Eigen::Map<Eigen::VectorXd>(
                               kept.data(), static_cast<int>(kept.size()))));
  };
  noise.mag_sigma = spread(kFieldNorm, mag_used, mag);
  noise.acc_sigma = spread(kGravityNorm, acc_used, acc);
  return noise;
}

NoiseModel InitialNoise(const Samples3& mag, const Samples3& acc,
                        const Calibration& calibration,
                        const std::vector<bool>& mag_used,
                        const std::vector<bool>& acc_used, double mag_noise,
                        double acc_noise) {
  if (mag_noise > 0 && acc_noise > 0) {
    return NoiseModel{mag_noise, acc_noise, calibration.field_norm,
                      calibration.gravity_norm};
  }
  NoiseModel noise = StartingNoise(mag, acc, calibration, mag_used, acc_used);
  if (mag_noise > 0) noise.mag_sigma = mag_noise;
  if (acc_noise > 0) noise.acc_sigma = acc_noise;
  return noise;
}

}  // namespace fieldcal
