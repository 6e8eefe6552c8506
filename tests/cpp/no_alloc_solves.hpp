// The no-allocation check shared by test_riccati.cpp and test_riccati_fixed.cpp: a CARE and a DARE
// solve with Eigen's malloc guard on (EIGEN_RUNTIME_NO_MALLOC) and every global operator new counted
// (alloc_counter.hpp; include this in the one translation unit of the test program).
#pragma once

#include <cstdio>

#include <hitchdyn/status.hpp>

#include "alloc_counter.hpp"
#include "check.hpp"

namespace hdtest {

/// Solves care(A, B, Q, R) -> (X, K) and dare(Ad, B, Q, R) -> (Xd, Kd) with allocation forbidden;
/// checks that nothing was allocated, that both returned Ok and that the counter works; prints the
/// size of the CARE solver under `label`.
template <class Care, class Dare, class MA, class MB, class MR, class MK>
void check_solves_allocate_nothing(Care& care, Dare& dare, const MA& A, const MA& Ad, const MB& B, const MA& Q,
                                   const MR& R, MA& X, MK& K, MA& Xd, MK& Kd, const char* label) {
  const long before = allocations().load();
  Eigen::internal::set_is_malloc_allowed(false);
  const hitchdyn::Status s1 = care.solve(A, B, Q, R, X, K);
  const hitchdyn::Status s2 = dare.solve(Ad, B, Q, R, Xd, Kd);
  Eigen::internal::set_is_malloc_allowed(true);
  const long after = allocations().load();
  CHECKF(after == before, "operator new called %ld times in the solves", after - before);
  CHECKF(s1 == hitchdyn::Status::Ok && s2 == hitchdyn::Status::Ok, "solves: %s %s", hitchdyn::status_name(s1),
         hitchdyn::status_name(s2));
  std::printf("sizeof(%s) = %zu bytes, heap allocations in the solves: %ld\n", label, sizeof(Care), after - before);
  CHECK(counter_sees_allocation());
}

}  // namespace hdtest
