/* One re-plan of a generated acados OCP solver in one call from Python.
 *
 * acados' ctypes wrapper (AcadosOcpSolver.set/get) costs ~9 us per field and stage, ~1 ms
 * for the guess and references of 40 nodes: ten times the solver's own time. This helper
 * writes the initial state, the references and the warm start, runs the Gauss-Newton
 * (SQP-RTI) iterations and reads the plan back, all through acados' C interface.
 * Built by predictive_control/experiments/peers/acados_solver.py against the headers of
 * the installed acados.
 */
#include "acados_c/ocp_nlp_interface.h"

int pc_acados_replan(ocp_nlp_config *config, ocp_nlp_dims *dims, ocp_nlp_in *in,
                     ocp_nlp_out *out, ocp_nlp_solver *solver, int N, int nx, int nu, int ny,
                     double *x0, double *xs, double *us, double *yref, double *yref_e,
                     int iterations, double *time_tot_s)
{
    /* x0: (nx); xs: (N+1) x nx, in: guess, out: plan; us: N x nu likewise;
       yref: N x ny (stages 0..N-1); yref_e: the terminal stage's. */
    ocp_nlp_constraints_model_set(config, dims, in, 0, "lbx", x0);
    ocp_nlp_constraints_model_set(config, dims, in, 0, "ubx", x0);
    for (int k = 0; k < N; k++) {
        ocp_nlp_cost_model_set(config, dims, in, k, "yref", yref + k * ny);
        ocp_nlp_out_set(config, dims, out, k, "x", xs + k * nx);
        ocp_nlp_out_set(config, dims, out, k, "u", us + k * nu);
    }
    ocp_nlp_cost_model_set(config, dims, in, N, "yref", yref_e);
    ocp_nlp_out_set(config, dims, out, N, "x", xs + N * nx);
    int status = 0;
    double total = 0.0;
    for (int i = 0; i < iterations; i++) {
        double t = 0.0;
        status = ocp_nlp_solve(solver, in, out);
        ocp_nlp_get(config, solver, "time_tot", &t);
        total += t;
        if (status == 1 || status == 4) /* NaN detected, QP failure */
            break;
    }
    for (int k = 0; k < N; k++) {
        ocp_nlp_out_get(config, dims, out, k, "x", xs + k * nx);
        ocp_nlp_out_get(config, dims, out, k, "u", us + k * nu);
    }
    ocp_nlp_out_get(config, dims, out, N, "x", xs + N * nx);
    *time_tot_s = total;
    return status;
}

