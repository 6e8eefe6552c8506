// hitchdyn: fixed-size types of the car-trailer model.
//
// State  x     = [v, r, phi, theta]   [m/s, rad/s, rad/s, rad]
//   v: lateral velocity of the vehicle CG (+ left), r: vehicle yaw rate (+ CCW),
//   phi = d(theta)/dt: hitch-angle rate, theta: hitch angle (trailer axis from vehicle axis, + CCW).
// Input  delta = [delta_f, delta_r, delta_t]   [rad], road-wheel steer angles, + CCW (steer left);
//   delta_t is measured from the trailer axis.
// The forward speed u [m/s] is a parameter of the model, never part of the input.
#pragma once

#include <Eigen/Core>

namespace hitchdyn {

inline constexpr int kNumStates = 4;  ///< [v, r, phi, theta]
inline constexpr int kNumInputs = 3;  ///< [delta_f, delta_r, delta_t]

/// Indices into the state and input vectors, by role.
enum StateIndex : int { kV = 0, kR = 1, kPhi = 2, kTheta = 3 };
enum InputIndex : int { kDeltaF = 0, kDeltaR = 1, kDeltaT = 2 };

template <typename T = double> using State = Eigen::Matrix<T, kNumStates, 1>;
template <typename T = double> using Input = Eigen::Matrix<T, kNumInputs, 1>;
template <typename T = double> using StateMatrix = Eigen::Matrix<T, kNumStates, kNumStates>;
template <typename T = double> using InputMatrix = Eigen::Matrix<T, kNumStates, kNumInputs>;

/// Ground pose of the vehicle: CG position [m] and heading [rad] in the ground frame
/// (X, Y right-handed, heading + CCW from X).
template <typename T = double> using Pose = Eigen::Matrix<T, 3, 1>;

/// Tyre and hitch quantities at one state, for diagnostics and result fields.
template <typename T = double>
struct Forces {
  T alpha_f{0}, alpha_r{0}, alpha_t{0};  ///< tyre slip angles [rad]
  T Fyf{0}, Fyr{0}, Fyt{0};              ///< axle lateral forces, each in its wheel's frame [N]
  T Fxh{0}, Fyh{0};                      ///< hitch force on the vehicle, vehicle axes [N]
  T ay{0};                               ///< lateral acceleration of the vehicle CG, v_dot + u r [m/s^2]
};

}  // namespace hitchdyn
