// hitchdyn: the closed loop on measurements: plant -> sensors -> estimator -> controller -> actuator.
//
// simulate_closed_loop_estimated() runs the chain of simulate_closed_loop() (controller.hpp) with
// the controller fed the estimator's state instead of the true one:
//   * the plant `m` is integrated by RK4 at dt, the controller ticked every Ts = ratio dt;
//   * at each tick the sensors (Sensors<T>, their Ts must be the controller's) measure the true
//     state, its rate (the model's derivatives at the current steer), the speed, the driver's front
//     steer and the applied rear steer;
//   * the estimator gets the channels meas[0..m-1] as its measurements (their valid bits mapped),
//     the measured front steer and applied rear steer as its inputs and the measured speed; a
//     channel without a new sample holds its last value (at the start: the true value, a settled
//     sensor);
//   * the controller gets the estimate's first four states, the measured front steer and speed;
//   * the command goes through the latency line and the actuator as in simulate_closed_loop().
// The plant side is simulate_closed_loop()'s own (detail::LoopPlant): the same checks before the
// first step (StepTooLong at the start refuses the run), and the run stops (plant_status) at a failed
// step, at StepTooLong, once |theta| passes theta_limit, and at a step whose RK4 stages pass the
// model's hitch-angle limit (HitchAngleLimit), whose crossing state is then the last row
// (crossing_row, at t_stop; the other outputs of that row hold the last tick's values, the applied
// steer is the actuator's at the crossing), as in simulate_closed_loop(). A sensor or estimator status other
// than Ok / MeasurementRejected is written to est_status_out and counted as a warning; the
// controller then still ticks on the last estimate.
//
// Outputs (caller-owned, n rows; all but x_out may be nullptr): x_out (n x 4), xhat_out (n x 4, the
// estimate the tick used), y_out (n x kNumSensors, the held measurements), valid_out (n, the sensors'
// valid mask of the tick), dr_out, ctl_status_out, est_status_out (n), applied_out (n).
// noexcept, no allocation.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "hitchdyn/controller.hpp"
#include "hitchdyn/estimator.hpp"
#include "hitchdyn/sensors.hpp"

namespace hitchdyn {

namespace detail {

// The checks of simulate_closed_loop_estimated() before the run, in its order: the parts ready,
// the arguments, the loop's own (check_loop_args), the estimator's size and channels, and the
// sensors ticking with the controller (their Ts = ratio dt).
template <class Model>
[[nodiscard]] Status check_estimated_loop_args(const Model& m, const Controller<typename Model::Scalar>& ctl,
                                               const Sensors<typename Model::Scalar>& sens,
                                               const Estimator<typename Model::Scalar>& est, const int* meas,
                                               const typename Model::StateVector& x0, typename Model::Scalar dt,
                                               int ratio, std::size_t n, const typename Model::Scalar* delta_f,
                                               const typename Model::Scalar* x_out,
                                               const ClosedLoopOptions<typename Model::Scalar>& opt) noexcept {
  using T = typename Model::Scalar;
  if (!m.ready() || !ctl.ready() || !sens.ready() || !est.ready()) return Status::InvalidParameter;
  if (n == 0 || delta_f == nullptr || x_out == nullptr || meas == nullptr || ratio < 1) return Status::InvalidArgument;
  const Status s = check_loop_args(dt, x0, opt);
  if (s != Status::Ok) return s;
  const int nm = est.measurements();
  if (est.states() < 4) return Status::InvalidArgument;
  for (int i = 0; i < nm; ++i)
    if (meas[i] < 0 || meas[i] >= kNumSensors || !sens.config().spec[meas[i]].enabled) return Status::InvalidArgument;
  const T Ts = T(ratio) * dt;
  if (!(std::abs(sens.config().Ts - Ts) <= T(1e-9) * Ts)) return Status::InvalidArgument;
  return Status::Ok;
}

}  // namespace detail

template <class Model>
[[nodiscard]] ClosedLoopResult simulate_closed_loop_estimated(
    const Model& m, Controller<typename Model::Scalar>& ctl, Sensors<typename Model::Scalar>& sens,
    Estimator<typename Model::Scalar>& est, const int* meas, const typename Model::StateVector& x0,
    typename Model::Scalar dt, int ratio, std::size_t n, const typename Model::Scalar* delta_f,
    typename Model::Scalar* x_out, typename Model::Scalar* xhat_out, typename Model::Scalar* y_out,
    std::uint32_t* valid_out, typename Model::Scalar* dr_out, std::int32_t* ctl_status_out,
    std::int32_t* est_status_out, typename Model::Scalar* applied_out = nullptr,
    const ClosedLoopOptions<typename Model::Scalar>& opt = {}) noexcept {
  using T = typename Model::Scalar;
  ClosedLoopResult res;
  res.plant_status = detail::check_estimated_loop_args(m, ctl, sens, est, meas, x0, dt, ratio, n, delta_f, x_out, opt);
  if (res.plant_status != Status::Ok) return res;
  const int nm = est.measurements();
  detail::LoopPlant<Model> plant(m, opt, dt, x0, ctl.last_command());
  if (!plant.start(n, delta_f[0], res)) return res;
  // held measurements: at the start, the true values (settled sensors)
  T held[kNumSensors];
  {
    SensorTruth<T> t0;
    t0.x = x0;
    t0.u = m.speed();
    t0.delta_f = std::isfinite(delta_f[0]) ? delta_f[0] : T(0);
    t0.delta_r = plant.applied();
    sensor_truth_values(t0, sens.config().acc_x, sens.config().acc_y, held);
  }
  Status last = Status::Ok, est_last = Status::Ok;
  std::uint32_t vmask = 0;
  T xh[kMaxEstimatorStates] = {};
  for (int j = 0; j < est.states(); ++j) xh[j] = est.state()[j];
  auto tick = [&](std::size_t k, T& dr) noexcept {
    const T df = std::isfinite(delta_f[k]) ? delta_f[k] : T(0);
    SensorTruth<T> t;
    t.x = plant.state();
    t.u = m.speed();
    t.delta_f = df;
    t.delta_r = plant.applied();
    State<T> xd;
    const Status sd = m.derivatives(t.x, Input<T>(df, t.delta_r, T(0)), xd);
    t.xdot = sd == Status::Ok ? xd : State<T>::Zero();
    est_last = sd == Status::Ok ? sens.sample(t, held, vmask) : sd;
    if (est_last == Status::Ok) {
      T ym[kMaxEstimatorMeasurements];
      std::uint32_t v = 0;
      for (int i = 0; i < nm; ++i) {
        ym[i] = held[meas[i]];
        v |= ((vmask >> meas[i]) & 1U) << i;
      }
      const T d2[2] = {held[static_cast<int>(SensorChannel::FrontSteer)], held[static_cast<int>(SensorChannel::RearSteer)]};
      est_last = est.update(ym, v, d2, held[static_cast<int>(SensorChannel::Speed)], xh);
    }
    if (est_last != Status::Ok) ++res.warnings;
    const State<T> xc(xh[0], xh[1], xh[2], xh[3]);
    last = ctl.tick(xc, held[static_cast<int>(SensorChannel::FrontSteer)], held[static_cast<int>(SensorChannel::Speed)], dr);
    return last;
  };
  auto row = [&](std::size_t k, T dr) noexcept {
    for (int j = 0; j < 4; ++j) x_out[4 * k + static_cast<std::size_t>(j)] = plant.state()[j];
    if (xhat_out != nullptr)
      for (int j = 0; j < 4; ++j) xhat_out[4 * k + static_cast<std::size_t>(j)] = xh[j];
    if (y_out != nullptr)
      for (int j = 0; j < kNumSensors; ++j) y_out[kNumSensors * k + static_cast<std::size_t>(j)] = held[j];
    if (valid_out != nullptr) valid_out[k] = vmask;
    if (dr_out != nullptr) dr_out[k] = dr;
    if (applied_out != nullptr) applied_out[k] = plant.applied();
    if (ctl_status_out != nullptr) ctl_status_out[k] = static_cast<std::int32_t>(last);
    if (est_status_out != nullptr) est_status_out[k] = static_cast<std::int32_t>(est_last);
  };
  plant.run(n, ratio, delta_f, tick, row, res);
  return res;
}

}  // namespace hitchdyn
