// What the two FMUs share (the plant, hitchdyn_fmu.cpp; the controller with its estimator,
// hitchdyn_controller_fmu.cpp): the modes of an instance, the importer's log, the local path of the
// resources folder's file: URI, and the calls neither supports (the FMU state and the directional
// derivatives: canGetAndSetFMUstate, canSerializeFMUstate and providesDirectionalDerivative are
// false in both model descriptions). Each FMU's source includes this once: the unsupported calls are
// defined here, over hd_fmu::unsupported(), which each FMU defines for its own instance type.
#ifndef HITCHDYN_FMU_COMMON_HPP
#define HITCHDYN_FMU_COMMON_HPP

#include <cstdarg>
#include <cstddef>
#include <cstdio>
#include <cstring>

#include "fmi2_api.h"

namespace hd_fmu {

enum class Mode { Instantiated, Initialization, Event, Continuous, StepComplete, Terminated, Error };

/// The message formatted here and handed to the importer's logger as a format with no conversions
/// ('%' signs replaced, so an importer that formats it again prints it as written). Errors and
/// warnings are always reported, the rest only with debug logging on.
inline void vlog(const fmi2CallbackFunctions& cb, const char* name, bool logging, fmi2Status st, const char* category,
                 const char* fmt, va_list ap) {
  if (cb.logger == nullptr) return;
  if (st < fmi2Error && st != fmi2Warning && !logging) return;
  char msg[640];
  std::vsnprintf(msg, sizeof msg, fmt, ap);
  for (char* q = msg; *q != '\0'; ++q)
    if (*q == '%') *q = '_';
  cb.logger(cb.componentEnvironment, name, st, category, msg);
}

inline int hex(char ch) {
  if (ch >= '0' && ch <= '9') return ch - '0';
  if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
  if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
  return -1;
}

/// The local path of a file: URI (file:///p, file:/p, file://localhost/p), percent-decoded, into out
/// (n bytes with the terminating 0); false for another scheme, a remote host, a bad escape or a path
/// that does not fit.
inline bool uri_to_path(const char* uri, char* out, std::size_t n) {
  if (uri == nullptr || std::strncmp(uri, "file:", 5) != 0) return false;
  const char* s = uri + 5;
  if (std::strncmp(s, "//localhost/", 12) == 0) s += 11;
  else if (std::strncmp(s, "///", 3) == 0) s += 2;
  else if (std::strncmp(s, "//", 2) == 0) return false;  // a remote host
  std::size_t k = 0;
  for (; *s != '\0'; ++s) {
    char ch = *s;
    if (ch == '%') {
      const int h1 = hex(s[1]), h2 = h1 < 0 ? -1 : hex(s[2]);
      if (h1 < 0 || h2 < 0) return false;
      ch = static_cast<char>(h1 * 16 + h2);
      s += 2;
    }
    if (k + 1 >= n) return false;
    out[k++] = ch;
  }
  out[k] = '\0';
  return true;
}

/// fmi2Error, with "<fn>: not supported" in the instance's log (c may be null). Defined by each FMU.
fmi2Status unsupported(fmi2Component c, const char* fn);

}  // namespace hd_fmu

extern "C" {

HD_FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate*) { return hd_fmu::unsupported(c, "fmi2GetFMUstate"); }
HD_FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate) { return hd_fmu::unsupported(c, "fmi2SetFMUstate"); }
HD_FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate*) { return hd_fmu::unsupported(c, "fmi2FreeFMUstate"); }
HD_FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate, size_t*) {
  return hd_fmu::unsupported(c, "fmi2SerializedFMUstateSize");
}
HD_FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate, fmi2Byte[], size_t) {
  return hd_fmu::unsupported(c, "fmi2SerializeFMUstate");
}
HD_FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte[], size_t, fmi2FMUstate*) {
  return hd_fmu::unsupported(c, "fmi2DeSerializeFMUstate");
}
HD_FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference[], size_t,
                                                       const fmi2ValueReference[], size_t, const fmi2Real[], fmi2Real[]) {
  return hd_fmu::unsupported(c, "fmi2GetDirectionalDerivative");
}

}  // extern "C"

#endif  // HITCHDYN_FMU_COMMON_HPP
