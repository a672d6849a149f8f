/* amb_cone_m5_data.c -- constants of controller "amb_cone_m5", printed round-trip exact
 * from design.json (digest 456a88d5266408ca). Matrices are row-major. Do not edit. */
#include "amb_cone_m5_data.h"

#define LIT(x) ((amb_cone_m5_real)(x))

/* physical range of each measurement: |y - y0| beyond it is a sensor fault (design.json y_range) [1 x 5] */
const amb_cone_m5_real amb_cone_m5_y_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};

/* range of each reference, |r - r0| (the controlled outputs' y_limit) [1 x 5] */
const amb_cone_m5_real amb_cone_m5_r_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};
