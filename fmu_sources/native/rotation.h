/* Unit quaternions and the log of a rotation matrix.
 *
 * Reproduces the quaternion algebra of fmu_sources/dmp/quaternion.py (unit_quaternion, multiply,
 * conjugate, log, exp, rotation_vector, normalise, from_matrix, to_matrix, goal_filter_step) and the
 * compiled fmu_sources/compiled/quaternion.py and fmu_sources/compiled/rotation.py (log3, equal to
 * pinocchio.log3). The same operations in the same order, so the numbers are bit-equal to the
 * Python ones where libm gives the same sqrt, sin, cos, atan2, acos (it does on Linux).
 *
 * Quaternions are double[4] (w, x, y, z), rotation vectors double[3], rotation matrices double[9]
 * row-major. Every output may be the same array as an input.
 */
#ifndef DMPCOSIM_ROTATION_H
#define DMPCOSIM_ROTATION_H

#include <stddef.h>

#include "native.h"

/* quaternion.IDENTITY */
extern const double QUAT_IDENTITY[4];

/* multiply: the Hamilton product a * b. */
void quat_multiply(const double a[4], const double b[4], double out[4]);

/* conjugate: q^-1 of a unit quaternion, (w, -x, -y, -z). */
void quat_conjugate(const double q[4], double out[4]);

/* log: atan2(|v|, w) v / |v| on the hemisphere w >= 0 (half the rotation angle times the axis). */
void quat_log(const double q[4], double out[3]);

/* exp: (cos |r|, sin |r| r / |r|). */
void quat_exp(const double r[3], double out[4]);

/* rotation_vector: 2 log(a * b^-1), the shortest rotation (rad, world axes) that takes b to a. */
void quat_rotation_vector(const double a[4], const double b[4], double out[3]);

/* normalise: q / |q|. */
void quat_normalise(const double q[4], double out[4]);

/* Whether a and b are the same 4 numbers (Python's tuple ==). */
int quat_equal(const double a[4], const double b[4]);

/* unit_quaternion(name, value): value normalised; refused (named `name`) when a value is not
 * finite or |value| <= 1e-9. */
NativeStatus quat_unit(const char *name, const double value[4], double out[4], char *why, size_t why_size);

/* from_matrix (from_matrix_readable): the unit quaternion (w >= 0) of a rotation matrix, Shepperd 1978. */
void quat_from_matrix(const double R[9], double out[4]);

/* to_matrix: the rotation matrix of a unit quaternion. */
void quat_to_matrix(const double q[4], double R[9]);

/* goal_filter_step: one exact step of the goal filter on the sphere,
 * goal <- exp((1 - exp(-alpha_g dt)) log(target * goal^-1)) * goal; refused unless alpha_g is finite >= 0. */
NativeStatus quat_goal_filter_step(const double goal[4], const double target[4], double alpha_g, double dt,
                                   double out[4], char *why, size_t why_size);

/* fmu_sources.compiled.rotation.log3 (= pinocchio.log3): the rotation vector theta * axis of a
 * rotation matrix, renormalised first, with Pinocchio's expansions near 0 and pi. */
void rot_log3(const double R[9], double out[3]);

#endif
