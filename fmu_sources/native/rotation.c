/* Reproduces fmu_sources/dmp/quaternion.py (its quaternion algebra) and the compiled
 * fmu_sources/compiled/quaternion.py and fmu_sources/compiled/rotation.py (log3). See rotation.h. */
#include "rotation.h"

#include <float.h>
#include <math.h>
#include <string.h>

#include "kernels.h" /* dmp_repr, dmp_repr_list */

const double QUAT_IDENTITY[4] = {1.0, 0.0, 0.0, 0.0};

/* quaternion.multiply: the Hamilton product. */
void quat_multiply(const double a[4], const double b[4], double out[4]) {
    double aw = a[0], ax = a[1], ay = a[2], az = a[3];
    double bw = b[0], bx = b[1], by = b[2], bz = b[3];
    out[0] = aw * bw - ax * bx - ay * by - az * bz;
    out[1] = aw * bx + ax * bw + ay * bz - az * by;
    out[2] = aw * by - ax * bz + ay * bw + az * bx;
    out[3] = aw * bz + ax * by - ay * bx + az * bw;
}

/* quaternion.conjugate. */
void quat_conjugate(const double q[4], double out[4]) {
    out[0] = q[0];
    out[1] = -q[1];
    out[2] = -q[2];
    out[3] = -q[3];
}

/* quaternion.log: on the hemisphere w >= 0 (the shorter of q and -q). */
void quat_log(const double q[4], double out[3]) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    if (w < 0.0) {
        w = -w;
        x = -x;
        y = -y;
        z = -z;
    }
    double n = sqrt(x * x + y * y + z * z);
    double scale = n > 1e-300 ? atan2(n, w) / n : 1.0;
    out[0] = scale * x;
    out[1] = scale * y;
    out[2] = scale * z;
}

/* quaternion.exp: sin(n) / n by its series 1 - n^2 / 6 below n = 1e-8. */
void quat_exp(const double r[3], double out[4]) {
    double rx = r[0], ry = r[1], rz = r[2];
    double n = sqrt(rx * rx + ry * ry + rz * rz);
    double s = n > 1e-8 ? sin(n) / n : 1.0 - n * n / 6.0;
    out[0] = cos(n);
    out[1] = s * rx;
    out[2] = s * ry;
    out[3] = s * rz;
}

/* quaternion.rotation_vector: 2 log(a * b^-1). */
void quat_rotation_vector(const double a[4], const double b[4], double out[3]) {
    double inv[4], prod[4], l[3];
    quat_conjugate(b, inv);
    quat_multiply(a, inv, prod);
    quat_log(prod, l);
    out[0] = 2.0 * l[0];
    out[1] = 2.0 * l[1];
    out[2] = 2.0 * l[2];
}

/* quaternion.normalise. */
void quat_normalise(const double q[4], double out[4]) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double inv = 1.0 / sqrt(w * w + x * x + y * y + z * z);
    out[0] = w * inv;
    out[1] = x * inv;
    out[2] = y * inv;
    out[3] = z * inv;
}

int quat_equal(const double a[4], const double b[4]) {
    return a[0] == b[0] && a[1] == b[1] && a[2] == b[2] && a[3] == b[3];
}

/* quaternion.unit_quaternion: checks.finite_vector(name, value, 4), then value / |value| with
 * |value| = sqrt of the sum of squares in order (what numpy's 4-element dot gives here). */
NativeStatus quat_unit(const char *name, const double value[4], double out[4], char *why, size_t why_size) {
    char text[200];
    for (int i = 0; i < 4; i++) {
        if (!isfinite(value[i])) {
            return native_refuse(why, why_size, NATIVE_REFUSED, "%s must be finite, got %s", name,
                                 dmp_repr_list(value, 4, text, sizeof text));
        }
    }
    double norm = sqrt(value[0] * value[0] + value[1] * value[1] + value[2] * value[2] + value[3] * value[3]);
    if (!(norm > 1e-9)) {
        return native_refuse(why, why_size, NATIVE_REFUSED, "%s must be a nonzero quaternion (w, x, y, z), got %s",
                             name, dmp_repr_list(value, 4, text, sizeof text));
    }
    for (int i = 0; i < 4; i++) out[i] = value[i] / norm;
    return NATIVE_OK;
}

/* quaternion.from_matrix_readable (kernels.quaternion.from_elements): Shepperd 1978, the largest
 * of the trace and the diagonal as pivot; normalised, on the hemisphere w >= 0. */
void quat_from_matrix(const double R[9], double out[4]) {
    double m00 = R[0], m01 = R[1], m02 = R[2];
    double m10 = R[3], m11 = R[4], m12 = R[5];
    double m20 = R[6], m21 = R[7], m22 = R[8];
    double trace = m00 + m11 + m22;
    double largest = m00; /* Python's max(m00, m11, m22): the first of the largest */
    if (m11 > largest) largest = m11;
    if (m22 > largest) largest = m22;
    double q[4], s;
    if (trace >= largest) {
        s = 2.0 * sqrt(1.0 + trace);
        q[0] = 0.25 * s;
        q[1] = (m21 - m12) / s;
        q[2] = (m02 - m20) / s;
        q[3] = (m10 - m01) / s;
    } else if (m00 >= m11 && m00 >= m22) {
        s = 2.0 * sqrt(1.0 + m00 - m11 - m22);
        q[0] = (m21 - m12) / s;
        q[1] = 0.25 * s;
        q[2] = (m01 + m10) / s;
        q[3] = (m02 + m20) / s;
    } else if (m11 >= m22) {
        s = 2.0 * sqrt(1.0 + m11 - m00 - m22);
        q[0] = (m02 - m20) / s;
        q[1] = (m01 + m10) / s;
        q[2] = 0.25 * s;
        q[3] = (m12 + m21) / s;
    } else {
        s = 2.0 * sqrt(1.0 + m22 - m00 - m11);
        q[0] = (m10 - m01) / s;
        q[1] = (m02 + m20) / s;
        q[2] = (m12 + m21) / s;
        q[3] = 0.25 * s;
    }
    quat_normalise(q, q);
    if (q[0] >= 0.0) {
        memcpy(out, q, sizeof q);
    } else {
        for (int i = 0; i < 4; i++) out[i] = -q[i];
    }
}

/* quaternion.to_matrix. */
void quat_to_matrix(const double q[4], double R[9]) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    R[0] = 1 - 2 * (y * y + z * z);
    R[1] = 2 * (x * y - w * z);
    R[2] = 2 * (x * z + w * y);
    R[3] = 2 * (x * y + w * z);
    R[4] = 1 - 2 * (x * x + z * z);
    R[5] = 2 * (y * z - w * x);
    R[6] = 2 * (x * z - w * y);
    R[7] = 2 * (y * z + w * x);
    R[8] = 1 - 2 * (x * x + y * y);
}

/* quaternion.goal_filter_step: d g/dt = 1/2 (alpha_g 2 log(target g^-1)) * g solved over dt. */
NativeStatus quat_goal_filter_step(const double goal[4], const double target[4], double alpha_g, double dt,
                                   double out[4], char *why, size_t why_size) {
    if (!(isfinite(alpha_g) && alpha_g >= 0.0)) { /* checks.non_negative("alpha_g") */
        char text[40];
        return native_refuse(why, why_size, NATIVE_REFUSED, "alpha_g must be a finite number >= 0, got %s",
                             dmp_repr(alpha_g, text, sizeof text));
    }
    double fraction = 1.0 - exp(-alpha_g * dt);
    double inv[4], prod[4], l[3], r[3], e[4], g[4];
    memcpy(g, goal, sizeof g);
    quat_conjugate(g, inv);
    quat_multiply(target, inv, prod);
    quat_log(prod, l);
    r[0] = fraction * l[0];
    r[1] = fraction * l[1];
    r[2] = fraction * l[2];
    quat_exp(r, e);
    quat_multiply(e, g, prod);
    quat_normalise(prod, out);
    return NATIVE_OK;
}

/* ---- log3 (kernels.rotation.log3, Pinocchio's log3_impl) ------------------------------------------ */

/* Pinocchio's TaylorSeriesExpansion<double>::precision<2>(): eps^(1/3), as Python computes eps ** (1 / 3). */
static const double LOG3_PREC = 0x1.965fea53d6e41p-18;

/* kernels.rotation._theta_axis (Pinocchio's internal::compute_theta_axis): angle and unit axis near
 * pi from the diagonal entry i0 of the renormalised matrix r (row-major). */
static void theta_axis(int i0, double val, const double r[9], double *angle, double axis[3]) {
    const double eps = DBL_EPSILON;
    int i1 = (i0 + 1) % 3;
    int i2 = (i0 + 2) % 3;
    double sign = r[3 * i2 + i1] >= r[3 * i1 + i2] ? 1.0 : -1.0;
    double s = sqrt(val + eps + eps * eps) * sign;
    double a0 = s / 2.0;
    double a1 = 1.0 / (2.0 * s) * (r[3 * i1 + i0] + r[3 * i0 + i1]);
    double a2 = 1.0 / (2.0 * s) * (r[3 * i2 + i0] + r[3 * i0 + i2]);
    double w = 1.0 / (2.0 * s) * (r[3 * i2 + i1] - r[3 * i1 + i2]);
    double x, y, z;
    if (i0 == 0) {
        x = a0, y = a1, z = a2;
    } else if (i0 == 1) {
        x = a2, y = a0, z = a1;
    } else {
        x = a1, y = a2, z = a0;
    }
    double norm = sqrt(x * x + y * y + z * z);
    *angle = 2.0 * atan2(norm, w);
    axis[0] = x / norm;
    axis[1] = y / norm;
    axis[2] = z / norm;
}

/* kernels.rotation.log3: columns 0 and 1 normalised, c2 = c0 x c1, c0 = c1 x c2; cos = (tr - 1) / 2;
 * near pi (cos < -1 + p) theta times the axis from the largest 2 R_ii - tr + 1; else theta / sin(theta)
 * times the axial vector of (R - R^T) / 2, theta = acos(cos) (sqrt(2 (1 - cos) + eps^2) above
 * tr = 3 - p; the series 1 + n^2/6 + 3 n^4/40 below theta = p). */
void rot_log3(const double m[9], double out[3]) {
    const double eps = DBL_EPSILON;
    double n0 = sqrt(m[0] * m[0] + m[3] * m[3] + m[6] * m[6]);
    double n1 = sqrt(m[1] * m[1] + m[4] * m[4] + m[7] * m[7]);
    double b0 = m[1] / n1, b1 = m[4] / n1, b2 = m[7] / n1;
    double a0 = m[0] / n0, a1 = m[3] / n0, a2 = m[6] / n0;
    double c0 = a1 * b2 - a2 * b1, c1 = a2 * b0 - a0 * b2, c2 = a0 * b1 - a1 * b0;
    double na0 = b1 * c2 - b2 * c1, na1 = b2 * c0 - b0 * c2, na2 = b0 * c1 - b1 * c0;
    a0 = na0, a1 = na1, a2 = na2;
    const double r[9] = {a0, b0, c0, a1, b1, c1, a2, b2, c2};
    double tr = (b1 + c2) + a0; /* the order of Pinocchio's build: bit-equal to pin.log3 */
    double cos_value = (tr - 1.0) / 2.0;
    if (!(cos_value >= -1.0 + LOG3_PREC)) { /* near pi: the axis from the largest diagonal entry */
        double v0 = 2.0 * a0 - tr + 1.0;
        double v1 = 2.0 * b1 - tr + 1.0;
        double v2 = 2.0 * c2 - tr + 1.0;
        int i0;
        double val;
        if (v0 >= v1) {
            if (v0 >= v2) {
                i0 = 0, val = v0;
            } else {
                i0 = 2, val = v2;
            }
        } else if (v1 >= v2) {
            i0 = 1, val = v1;
        } else {
            i0 = 2, val = v2;
        }
        double theta, axis[3];
        theta_axis(i0, val, r, &theta, axis);
        out[0] = theta * axis[0];
        out[1] = theta * axis[1];
        out[2] = theta * axis[2];
        return;
    }
    double theta;
    if (tr <= 3.0 - LOG3_PREC) {
        theta = acos(cos_value);
    } else {
        theta = sqrt(2.0 * (1.0 - cos_value) + eps * eps);
    }
    double x = 0.5 * (b2 - c1);
    double y = 0.5 * (c0 - a2);
    double z = 0.5 * (a1 - b0);
    double t;
    if (theta >= LOG3_PREC) {
        t = theta / sin(theta);
    } else {
        double n2 = x * x + y * y + z * z;
        t = 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0;
    }
    out[0] = t * x;
    out[1] = t * y;
    out[2] = t * z;
}
