#include "apps/exit.h"

#include <iostream>

#include "apps/interrupt.h"

namespace fieldcal::apps {

int Fail(const Status& status) {
  std::cerr << "fieldcal: " << status.message() << "\n";
  switch (status.code()) {
    case StatusCode::kOk:
      return 0;
    case StatusCode::kInvalidInput:
      return kExitBadInput;
    case StatusCode::kDegenerate:
      return kExitDegenerate;
    case StatusCode::kFitFailed:
      return kExitFitFailed;
    case StatusCode::kIoError:
      return kExitIoError;
    case StatusCode::kCancelled:
      return InterruptExitCode();
  }
  return kExitUsage;
}

}  // namespace fieldcal::apps
