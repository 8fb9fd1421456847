// What every report page promises (apps/report/page.h), checked by
// report_test and report_fuzzer.
#pragma once

#include <string>

#include "apps/report/page.h"

namespace fieldcal::testing {

/// A whole HTML page with every section of kSectionIds.
inline bool HasEverySection(const std::string& page) {
  if (page.rfind("<!DOCTYPE html>", 0) != 0 || page.size() < 8 ||
      page.compare(page.size() - 8, 8, "</html>\n") != 0) {
    return false;
  }
  for (const char* id : apps::report::kSectionIds) {
    if (page.find("<section id=\"" + std::string(id) + "\">") ==
        std::string::npos) {
      return false;
    }
  }
  return true;
}

/// No "nan" or "inf" inside a plot (an <svg> element): every position, size
/// and tick label finite. The page's text outside the plots may say "n/a"
/// or quote the file's method name.
inline bool PlotsAreFinite(const std::string& page) {
  for (size_t begin = page.find("<svg"); begin != std::string::npos;
       begin = page.find("<svg", begin + 1)) {
    const size_t end = page.find("</svg>", begin);
    if (end == std::string::npos) return false;
    const std::string plot = page.substr(begin, end - begin);
    if (plot.find("nan") != std::string::npos ||
        plot.find("inf") != std::string::npos) {
      return false;
    }
  }
  return true;
}

}  // namespace fieldcal::testing
