/* amb_cone_data.c -- constants of controller "amb_cone", printed round-trip exact
 * from design.json (digest c3d83382dd4a42a3). Matrices are row-major. Do not edit. */
#include "amb_cone_data.h"

#define LIT(x) ((amb_cone_real)(x))

/* physical range of each measurement: |y - y0| beyond it is a sensor fault (design.json y_range) [1 x 5] */
const amb_cone_real amb_cone_y_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};

/* range of each reference, |r - r0| (the controlled outputs' y_limit) [1 x 5] */
const amb_cone_real amb_cone_r_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};
