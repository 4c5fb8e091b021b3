/* Reading the reference generator's (and the orientation reference's) parameters and goal inputs from
 * a standalone FMU's values (model.h: ModelIo, by the generated VR_* / SLOT_*) into the C cores'
 * parameter structs. Shared by every glue whose FMU declares the reference parameters under their
 * names (fmu_sources/cores/coupled_dmp.py reference_parameters: CoupledDmp, CoupledDmpController_<robot>);
 * the orientation part exists when the FMU declares `orientation` (orientation_parameters and the
 * g_o input of fmu_sources/cores/orientation_reference.py: the controllers).
 *
 * The backend has checked every parameter against its declaration before model_build (bounds,
 * choices); the cores check the rest (learning, demo_file) with the Python's words.
 *
 * Initial goals: as in the Python flavour, where a core is built from the *parameters* only
 * (CoreSkin.parameters() holds no input), the cores' params.g / g_o are the declared start values of
 * the g / g_o inputs (split_goal, split_orientation_goal); the current input values reach the cores
 * through u at each outputs/step call (reference_io_inputs), before the start latch placing the
 * motion with them.
 *
 * demo_file: passed as given. The Python flavour opens it with pathlib (from_csv: relative to the
 * working directory of the host process, absolute as it is; never the FMU's resources), and fopen
 * does the same, so io->resources is not used.
 *
 * The strings of the params (demo_file, formulation, canonical_clock, regression, integrator) point
 * into io->string: valid until the next fmi2SetString, i.e. for the duration of a model_build.
 */
#ifndef DMPCOSIM_REFERENCE_IO_H
#define DMPCOSIM_REFERENCE_IO_H

#include <stddef.h>

#include "canonical.h"
#include "model.h"
#include "native.h"
#include "reference_generator.h"

#ifdef VR_orientation
#include "orientation_reference.h"
#define REFERENCE_IO_ORIENTATION 1
#else
#define REFERENCE_IO_ORIENTATION 0
#endif

/* ReferenceParams from the parameters coupling, phase_stop, tau_dmp, k, d, alpha_s, a_sig, c_sig,
 * demo_file, n_kernels, formulation, canonical_clock, regression, integrator, goal_input, alpha_g; g = the declared
 * start of the g input (see above). */
void reference_io_read(const ModelIo *io, ReferenceParams *params);

/* The canonical clock params resolve to (AUTO_CLOCK: "auto" = exponential for bio, linear for classic);
 * refused with the words of checks.one_of for an unknown name (the backend has checked the choices). */
NativeStatus reference_io_clock(const ReferenceParams *params, DmpClock *clock, char *why, size_t why_size);

/* The reference's input array u = [p (3), g (3)] from the measured position p and the FMU's g input
 * (io->real[VR_g..VR_g+2]): the u of reference_outputs / reference_step with nu = 6. */
void reference_io_inputs(const ModelIo *io, const double p[3], double u[6]);

#if REFERENCE_IO_ORIENTATION
/* orientation: 0 "hold", 1 "dmp" (the backend has checked the choice); -1 for anything else. */
int reference_io_orientation_mode(const ModelIo *io);

/* OrientationReferenceParams of the FMU (OrientationReference's arguments in ControllerCore): g_o = the
 * declared start of the g_o input (raw: orientation_reference_init normalises it, refusing a zero one),
 * error_scale = orientation_error_scale, and from the reference's params: coupling, tau = tau_dmp, k, d,
 * alpha_s, canonical_clock resolved (reference_io_clock), n_kernels, goal_input, alpha_g. */
NativeStatus reference_io_read_orientation(const ModelIo *io, const ReferenceParams *reference,
                                           OrientationReferenceParams *params, char *why, size_t why_size);

/* The FMU's current g_o input, raw (io->real[VR_g_o..VR_g_o+3]; quat_unit("g_o", ...) it for the cores). */
void reference_io_orientation_goal(const ModelIo *io, double g_o[4]);
#endif

#endif
