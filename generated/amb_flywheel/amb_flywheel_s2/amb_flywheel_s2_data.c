/* amb_flywheel_s2_data.c -- constants of controller "amb_flywheel_s2", printed round-trip exact
 * from design.json (digest a524cacf0582a7ef). Matrices are row-major. Do not edit. */
#include "amb_flywheel_s2_data.h"

#define LIT(x) ((amb_flywheel_s2_real)(x))

/* physical range of each measurement: |y - y0| beyond it is a sensor fault (design.json y_range) [1 x 5] */
const amb_flywheel_s2_real amb_flywheel_s2_y_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};

/* range of each reference, |r - r0| (the controlled outputs' y_limit) [1 x 5] */
const amb_flywheel_s2_real amb_flywheel_s2_r_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};
