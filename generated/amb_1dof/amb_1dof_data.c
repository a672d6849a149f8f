/* amb_1dof_data.c -- constants of controller "amb_1dof", printed round-trip exact
 * from design.json (digest 26e7a1058594c92e). Matrices are row-major. Do not edit. */
#include "amb_1dof_data.h"

#define LIT(x) ((amb_1dof_real)(x))

/* physical range of each measurement: |y - y0| beyond it is a sensor fault (design.json y_range) [1 x 1] */
const amb_1dof_real amb_1dof_y_limit[1] = {
LIT(0.0006)
};

/* range of each reference, |r - r0| (the controlled outputs' y_limit) [1 x 1] */
const amb_1dof_real amb_1dof_r_limit[1] = {
LIT(0.0006)
};
