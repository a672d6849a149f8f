/* amb_flywheel_s0_data.c -- constants of controller "amb_flywheel_s0", printed round-trip exact
 * from design.json (digest 0d53a8cd5145c77c). Matrices are row-major. Do not edit. */
#include "amb_flywheel_s0_data.h"

#define LIT(x) ((amb_flywheel_s0_real)(x))

/* physical range of each measurement: |y - y0| beyond it is a sensor fault (design.json y_range) [1 x 5] */
const amb_flywheel_s0_real amb_flywheel_s0_y_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};

/* range of each reference, |r - r0| (the controlled outputs' y_limit) [1 x 5] */
const amb_flywheel_s0_real amb_flywheel_s0_r_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};
