#include "fieldcal/estimator/models.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>
#include <glog/logging.h>
#include <Eigen/Eigenvalues>

#include "fieldcal/estimator/diagnosis.h"
#include "fieldcal/estimator/parameters.h"
#include "fieldcal/estimator/robust.h"

namespace fieldcal {
namespace {

// Mean norm of calibrated readings relative to the output norm beyond which a
// held K = I is taken to be in the wrong units.
constexpr double kUnitsTolerance = 0.2;

// The matrix of `model` nearest to K up to a rotation on the left.
Eigen::Matrix3d ProjectOnModel(SensorModel model, const Eigen::Matrix3d& K) {
  const Eigen::Matrix3d gram = K.transpose() * K;
  const Eigen::Matrix3d upper = Eigen::LLT<Eigen::Matrix3d>(gram).matrixU();
  switch (model) {
    case SensorModel::kFull:
      return K;
    case SensorModel::kSymmetric: {
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(gram);
      return eig.eigenvectors() * eig.eigenvalues().cwiseSqrt().asDiagonal() *
             eig.eigenvectors().transpose();
    }
    case SensorModel::kDiagonal:
      return upper.diagonal().asDiagonal();
    case SensorModel::kSphere:
      return Eigen::Matrix3d::Identity() * upper.trace() / 3.0;
    case SensorModel::kBias:
    case SensorModel::kFixed:
      return Eigen::Matrix3d::Identity();
  }
  return K;
}

bool Held(SensorModel model) {
  return model == SensorModel::kBias || model == SensorModel::kFixed;
}

// One sensor's start under its model; `other` is rotated into its frame
// when `rotate_other`.
Status Restrict(SensorModel model, const std::optional<SensorCalibration>& given,
                const Samples3& raw, const std::vector<bool>& used,
                double norm, const char* name, SensorCalibration* sensor,
                SensorCalibration* other, bool rotate_other) {
  Eigen::Matrix3d K = given ? given->K : ProjectOnModel(model, sensor->K);
  if (given && !Held(model)) K = ProjectOnModel(model, given->K);
  Eigen::Vector3d b = sensor->b;
  if (given && (model == SensorModel::kFixed || !Held(model))) b = given->b;
  if (model == SensorModel::kFixed && !given) b.setZero();
  if (Held(model) && !given) {
    std::vector<double> norms;
    for (int i = 0; i < raw.cols(); ++i) {
      if (used.empty() || used[i]) norms.push_back((raw.col(i) - b).norm());
    }
    if (norms.empty()) return Status::Ok();
    const double median = Median(Eigen::Map<const Eigen::VectorXd>(
        norms.data(), static_cast<Eigen::Index>(norms.size())));
    if (std::abs(median / norm - 1.0) > kUnitsTolerance) {
      std::ostringstream m;
      m << "the " << name << " model '" << SensorModelName(model)
        << "' holds K = I, so the raw readings must be in output units, but "
           "their median norm is "
        << median << " against " << norm << "; give the norm in raw units or "
        << "a calibration file for that sensor";
      return InvalidInput(m.str());
    }
  }
  if (rotate_other) {
    other->K = NearestRotation(K * sensor->K.inverse()) * other->K;
  }
  sensor->K = K;
  sensor->b = b;
  return Status::Ok();
}

}  // namespace

std::string ModelPairName(SensorModel mag_model, SensorModel acc_model) {
  return std::string(SensorModelName(mag_model)) + "/" +
         SensorModelName(acc_model);
}

StatusOr<Calibration> InitializeModels(const Calibration& two_step,
                                       const Samples3& mag, const Samples3& acc,
                                       const std::vector<bool>& mag_used,
                                       const std::vector<bool>& acc_used,
                                       const ModelOptions& options) {
  const bool mag_full = options.mag_model == SensorModel::kFull;
  const bool acc_full = options.acc_model == SensorModel::kFull;
  Calibration c = ToGauge(two_step, Gauge::kMagUpper);
  if (mag_full && acc_full) return ToGauge(c, options.gauge);
  // The first restricted sensor fixes the frame; the other follows it.
  if (!mag_full) {
    if (Status s = Restrict(options.mag_model, options.mag_given, mag, mag_used,
                            c.field_norm, "magnetometer", &c.mag, &c.acc,
                            /*rotate_other=*/true);
        !s.ok()) {
      return s;
    }
  }
  if (!acc_full) {
    if (Status s = Restrict(options.acc_model, options.acc_given, acc, acc_used,
                            c.gravity_norm, "accelerometer", &c.acc, &c.mag,
                            /*rotate_other=*/mag_full);
        !s.ok()) {
      return s;
    }
  }
  c.mag_model = options.mag_model;
  c.acc_model = options.acc_model;
  c.gauge = mag_full ? Gauge::kAccFrame : Gauge::kMagFrame;
  return c;
}

namespace {

// Each sensor's own ellipsoid fit, the yardstick of every pair's pulls.
struct PullReferences {
  NormPullReference mag;
  NormPullReference acc;
};

// Fits one pair of models; `joint` carries the noise to weigh it with (or
// none: estimated, then returned in *noise).
ModelCandidate FitCandidate(const Samples3& mag, const Samples3& acc,
                            const Calibration& two_step, ModelOptions models,
                            const ModelChoiceOptions& choice,
                            const JointOptions& joint,
                            const PullReferences& pulls,
                            std::optional<JointResult>* fitted) {
  ModelCandidate c;
  c.mag_model = models.mag_model;
  c.acc_model = models.acc_model;
  StatusOr<Calibration> start = InitializeModels(
      two_step, mag, acc, joint.mag_used, joint.acc_used, models);
  if (!start.ok()) {
    c.note = "not tried: " + start.status().message();
    return c;
  }
  StatusOr<JointResult> fit = CalibrateJoint(mag, acc, *start, joint);
  if (!fit.ok()) {
    // Degenerate (the covariance names what is undetermined) or no fit.
    c.note = fit.status().message();
    return c;
  }
  c.fitted = true;
  c.calibration = fit->calibration;
  c.parameters = static_cast<int>(fit->uncertainty.names.size());
  c.residuals = fit->residuals;
  c.cost = fit->cost;
  // BIC. With the noise held at one reference level the Sampson-normalised
  // residuals are, to first order, raw-space distances over sigma and
  // independent, so 2 cost is -2 log L up to a constant shared by every
  // candidate (with a robust loss: of the heavy-tailed density whose
  // negative log is rho). BIC = -2 log L + k ln n weighs the fit against
  // the parameters; the least BIC approximates the model most probable
  // given the data.
  c.bic = 2.0 * c.cost + c.parameters * std::log(double(c.residuals));
  const std::vector<ParameterDetermination> ranked =
      RankParameters(fit->calibration, fit->uncertainty);
  c.weakest = ranked.front().name;
  c.weakest_relative_stddev = ranked.front().relative_stddev;
  c.mag_pull = pulls.mag.Of(fit->calibration.mag).statistic;
  c.acc_pull = pulls.acc.Of(fit->calibration.acc).statistic;
  c.determined = c.weakest_relative_stddev <= choice.max_relative_stddev;
  if (!c.determined) {
    std::ostringstream m;
    m << c.weakest << " determined to " << 100 * c.weakest_relative_stddev
      << " % only (bound " << 100 * choice.max_relative_stddev << " %)";
    c.note = m.str();
  }
  *fitted = std::move(*fit);
  return c;
}

// A pair whose restriction a sensor's own norm rejects is no candidate: its
// NormPull beyond the richest fitted pair's by more than chance. (Both
// pulls are measured against the same ellipsoid fit, so the difference is
// the restriction's own.)
void RejectPulledCandidates(std::vector<ModelCandidate>* candidates) {
  const ModelCandidate* richest = nullptr;
  for (const ModelCandidate& c : *candidates) {
    if (c.fitted) {
      richest = &c;
      break;
    }
  }
  if (richest == nullptr) return;
  for (ModelCandidate& c : *candidates) {
    if (!c.determined) continue;
    const double excess = std::max(c.mag_pull - richest->mag_pull,
                                   c.acc_pull - richest->acc_pull);
    if (excess > kNormPullThreshold) {
      c.determined = false;
      std::ostringstream m;
      m << "a sensor's own norm rejects the restriction (its norm-pull "
           "statistic exceeds the richest pair's by "
        << excess << ", " << kNormPullThreshold << " by chance)";
      c.note = m.str();
    }
  }
}

// A pair with a symmetric model holds the rotation between the sensors; it
// is a candidate only when the same shapes with the rotation free (the
// symmetric model made full) are not determined: the rotation is held only
// where the data leave it undetermined.
void RejectNeedlessAlignment(std::vector<ModelCandidate>* candidates) {
  const auto freed = [](SensorModel m) {
    return m == SensorModel::kSymmetric ? SensorModel::kFull : m;
  };
  for (ModelCandidate& c : *candidates) {
    if (!c.determined || (c.mag_model != SensorModel::kSymmetric &&
                          c.acc_model != SensorModel::kSymmetric)) {
      continue;
    }
    for (const ModelCandidate& other : *candidates) {
      if (other.mag_model == freed(c.mag_model) &&
          other.acc_model == freed(c.acc_model) && other.determined) {
        c.determined = false;
        c.note = "the rotation between the sensors is determined (" +
                 ModelPairName(other.mag_model, other.acc_model) +
                 "): not held";
      }
    }
  }
}

// Why no candidate is determined, in one sentence: the closest (fitted,
// its weakest parameter least uncertain) and how the others failed, each
// kind with its first reason.
std::string NoModelDetermined(const std::vector<ModelCandidate>& candidates) {
  const ModelCandidate* closest = nullptr;
  const ModelCandidate* first_failed = nullptr;
  const ModelCandidate* first_untried = nullptr;
  int failed = 0, untried = 0, undetermined = 0;
  for (const ModelCandidate& c : candidates) {
    if (c.fitted) {
      ++undetermined;
      if (closest == nullptr ||
          c.weakest_relative_stddev < closest->weakest_relative_stddev) {
        closest = &c;
      }
    } else if (c.note.rfind("not tried", 0) == 0) {
      if (untried++ == 0) first_untried = &c;
    } else if (failed++ == 0) {
      first_failed = &c;
    }
  }
  // "pair: reason", the reason's first clause (its advice is for one fit).
  const auto example = [](const ModelCandidate& c, size_t skip = 0) {
    const std::string reason = c.note.substr(skip);
    return ModelPairName(c.mag_model, c.acc_model) + ": " +
           reason.substr(0, reason.find(';'));
  };
  std::string m = "no model the data determines (" +
                  std::to_string(candidates.size()) + " pairs tried)";
  if (closest != nullptr) {
    m += "; the closest, " + example(*closest);
    --undetermined;
  }
  if (undetermined > 0) {
    m += "; " + std::to_string(undetermined) + " more leave a parameter undetermined";
  }
  if (failed > 0) {
    m += "; " + std::to_string(failed) + " did not fit (" +
         example(*first_failed) + ")";
  }
  if (untried > 0) {
    m += "; " + std::to_string(untried) + " not tried (" +
         example(*first_untried, std::string("not tried: ").size()) + ")";
  }
  return m + ". Record more attitudes (turn the board about every axis) or "
             "give a sensor's calibration (--mag_calibration, "
             "--acc_calibration)";
}

}  // namespace

StatusOr<ModelChoice> ChooseModels(const Samples3& mag, const Samples3& acc,
                                   const Calibration& two_step,
                                   const ModelOptions& models,
                                   const ModelChoiceOptions& choice,
                                   const JointOptions& joint) {
  CHECK(!joint.prior) << "a prior decides the weak parameters itself";
  const auto ladder = [](bool choose, SensorModel kept) {
    return choose ? std::vector<SensorModel>(std::begin(kModelLadder),
                                             std::end(kModelLadder))
                  : std::vector<SensorModel>{kept};
  };
  ModelChoice out;
  out.models = models;
  JointOptions weighed = joint;
  weighed.compute_covariance = true;
  weighed.widen_for_correlation = false;
  const bool have_noise_given = joint.mag_noise > 0 && joint.acc_noise > 0;
  bool have_noise = have_noise_given;
  const PullReferences pulls{
      NormPullReference(mag, joint.mag_used, two_step.field_norm),
      NormPullReference(acc, joint.acc_used, two_step.gravity_norm)};
  for (SensorModel m : ladder(choice.choose_mag, models.mag_model)) {
    for (SensorModel a : ladder(choice.choose_acc, models.acc_model)) {
      if (m == SensorModel::kFixed && a == SensorModel::kFixed) continue;
      if (choice.hold_alignment &&
          (m == SensorModel::kFull || a == SensorModel::kFull)) {
        continue;
      }
      const bool another_gauge =
          (m == SensorModel::kSymmetric && a == SensorModel::kFull) ||
          (m == SensorModel::kFull && a == SensorModel::kSymmetric);
      if (another_gauge) continue;
      ModelOptions pair = models;
      pair.mag_model = m;
      pair.acc_model = a;
      std::optional<JointResult> fit;
      out.candidates.push_back(
          FitCandidate(mag, acc, two_step, pair, choice, weighed, pulls,
                       &fit));
      if (!have_noise && out.candidates.back().fitted) {
        // The richest fit sets the yardstick for all the others.
        weighed.mag_noise = fit->mag_noise;
        weighed.acc_noise = fit->acc_noise;
        have_noise = true;
      }
    }
  }
  out.max_relative_stddev = choice.max_relative_stddev;
  out.mag_noise = weighed.mag_noise;
  out.acc_noise = weighed.acc_noise;
  RejectPulledCandidates(&out.candidates);
  RejectNeedlessAlignment(&out.candidates);
  for (size_t k = 0; k < out.candidates.size(); ++k) {
    const ModelCandidate& c = out.candidates[k];
    if (c.determined &&
        (out.chosen < 0 || c.bic < out.candidates[out.chosen].bic)) {
      out.chosen = static_cast<int>(k);
    }
  }
  if (out.chosen < 0) return Degenerate(NoModelDetermined(out.candidates));
  out.models.mag_model = out.candidates[out.chosen].mag_model;
  out.models.acc_model = out.candidates[out.chosen].acc_model;
  return out;
}

}  // namespace fieldcal
