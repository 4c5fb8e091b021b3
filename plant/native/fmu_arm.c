/* The Arm_<robot> FMU's glue (fmu_sources/native/model.h) over the C plant core arm.c: what the skin
 * fmu_sources/skins/arm.py (ArmSkin over fmu_sources/skins/robot_skin.py) is to plant/arm.py
 * (ArmModel). The robot is compiled in: its generated rigid-body functions (<robot>_dynamics.c,
 * dynamics_size.h: DYN_NQ joints, plant/native/codegen.py) and the variable table generated from
 * ArmModel.declarations(robot) (model_variables.h: VR_<name>, N_<name>).
 *
 * Parameters (fixed, as in the Python flavour): payload_mass, q0, qd0, viscous_friction,
 * coulomb_friction, coulomb_velocity, joint_limits, q_min, q_max, limit_stiffness, limit_damping,
 * h_max. The backend checks each against its declaration first (the words of
 * fmu_sources.interface.checks.check_value); arm_init then refuses q_min[i] >= q_max[i] with ArmModel's message.
 * q0 may lie beyond q_min / q_max (declared so: the end stop then pushes back).
 * Inputs tau, F_ext, M_ext, held over each doStep (RK4 in sub-steps of at most h_max); outputs q, qd,
 * p, v, at_limit, limit_torque. No direct feedthrough: the outputs for t + h are computed right
 * after each step, from the state only. A step that arm_step refuses (too many sub-steps, a state
 * that would become non-finite) leaves the state as it was: doStep answers fmi2Discard, as the
 * Python skin does for ArmModel.step's ValueError.
 */
#include <string.h>

#include "arm.h"
#include "model.h"

/* The declared sizes (from the slave's declarations) are the generated dynamics' (DYN_NQ): a build
 * that mixed two robots would not compile. */
typedef char arm_sizes_agree[(N_q0 == DYN_NQ && N_qd0 == DYN_NQ && N_viscous_friction == DYN_NQ &&
                              N_coulomb_friction == DYN_NQ && N_coulomb_velocity == DYN_NQ && N_q_min == DYN_NQ &&
                              N_q_max == DYN_NQ && N_limit_stiffness == DYN_NQ && N_limit_damping == DYN_NQ &&
                              N_tau == DYN_NQ && N_F_ext == 3 && N_M_ext == 3 && N_q == DYN_NQ &&
                              N_qd == DYN_NQ && N_p == 3 && N_v == 3 && N_at_limit == 1 &&
                              N_limit_torque == DYN_NQ)
                                 ? 1
                                 : -1];

/* The kind's state: the parameters latched at the build (ArmModel's attributes) and (q, qd). */
typedef struct {
    ArmParams params;
    ArmState state;
} ArmCore;

size_t model_core_size(void) { return sizeof(ArmCore); }

static void read_vector(const ModelIo *io, int vr, double *out) { memcpy(out, &io->real[vr], DYN_NQ * sizeof(double)); }

/* ArmModel.__init__'s checked values (the backend has checked them against their declarations). */
static void read_params(const ModelIo *io, ArmParams *p) {
    p->payload_mass = io->real[VR_payload_mass];
    read_vector(io, VR_q0, p->q0);
    read_vector(io, VR_qd0, p->qd0);
    read_vector(io, VR_viscous_friction, p->viscous_friction);
    read_vector(io, VR_coulomb_friction, p->coulomb_friction);
    read_vector(io, VR_coulomb_velocity, p->coulomb_velocity);
    p->joint_limits = io->integer[VR_joint_limits] != 0;
    read_vector(io, VR_q_min, p->q_min);
    read_vector(io, VR_q_max, p->q_max);
    read_vector(io, VR_limit_stiffness, p->limit_stiffness);
    read_vector(io, VR_limit_damping, p->limit_damping);
    p->h_max = io->real[VR_h_max];
}

/* ArmModel(robot, params): the parameters, then (q, qd) = (q0, qd0). */
NativeStatus model_build(ModelIo *io, char *why, size_t why_size) {
    ArmCore *core = (ArmCore *)io->core;
    read_params(io, &core->params);
    return arm_init(&core->params, &core->state, why, why_size);
}

/* The Python skin's retune: make_core(new parameters), then set_state(old core's get_state()). */
NativeStatus model_retune(ModelIo *io, const void *old_core, char *why, size_t why_size) {
    NativeStatus status = model_build(io, why, why_size);
    if (status != NATIVE_OK)
        return status;
    double x[ARM_NX];
    arm_get_state(&((const ArmCore *)old_core)->state, x);
    return arm_set_state(&((ArmCore *)io->core)->state, x, why, why_size);
}

/* ArmModel.outputs: y = (q, qd, p, v, at_limit, limit_torque) from the state (no feedthrough: t and the
 * inputs are not read), each declared output at its value reference. */
NativeStatus model_outputs(ModelIo *io, double t, char *why, size_t why_size) {
    (void)t;
    (void)why;
    (void)why_size;
    const ArmCore *core = (const ArmCore *)io->core;
    double y[ARM_NY];
    arm_outputs(&core->params, &core->state, y);
    memcpy(&io->real[VR_q], y + ARM_Y_Q, DYN_NQ * sizeof(double));
    memcpy(&io->real[VR_qd], y + ARM_Y_QD, DYN_NQ * sizeof(double));
    memcpy(&io->real[VR_p], y + ARM_Y_P, 3 * sizeof(double));
    memcpy(&io->real[VR_v], y + ARM_Y_V, 3 * sizeof(double));
    io->real[VR_at_limit] = y[ARM_Y_AT_LIMIT];
    memcpy(&io->real[VR_limit_torque], y + ARM_Y_LIMIT_TORQUE, DYN_NQ * sizeof(double));
    return NATIVE_OK;
}

/* ArmModel.step(t, h, u) with u = [tau, F_ext, M_ext] held: refused (state untouched) with its messages. */
NativeStatus model_step(ModelIo *io, double t, double h, char *why, size_t why_size) {
    ArmCore *core = (ArmCore *)io->core;
    double u[ARM_NU];
    memcpy(u + ARM_U_TAU, &io->real[VR_tau], DYN_NQ * sizeof(double));
    memcpy(u + ARM_U_F_EXT, &io->real[VR_F_ext], 3 * sizeof(double));
    memcpy(u + ARM_U_M_EXT, &io->real[VR_M_ext], 3 * sizeof(double));
    return arm_step(&core->params, &core->state, t, h, u, why, why_size);
}
