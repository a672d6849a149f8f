/* amb_flywheel_s4_data.c -- constants of controller "amb_flywheel_s4", printed round-trip exact
 * from design.json (digest d48f01d12918348b). Matrices are row-major. Do not edit. */
#include "amb_flywheel_s4_data.h"

#define LIT(x) ((amb_flywheel_s4_real)(x))

/* physical range of each measurement: |y - y0| beyond it is a sensor fault (design.json y_range) [1 x 5] */
const amb_flywheel_s4_real amb_flywheel_s4_y_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};

/* range of each reference, |r - r0| (the controlled outputs' y_limit) [1 x 5] */
const amb_flywheel_s4_real amb_flywheel_s4_r_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};
