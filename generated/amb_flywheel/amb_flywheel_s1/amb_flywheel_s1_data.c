/* amb_flywheel_s1_data.c -- constants of controller "amb_flywheel_s1", printed round-trip exact
 * from design.json (digest 590ba639d46f4c21). Matrices are row-major. Do not edit. */
#include "amb_flywheel_s1_data.h"

#define LIT(x) ((amb_flywheel_s1_real)(x))

/* physical range of each measurement: |y - y0| beyond it is a sensor fault (design.json y_range) [1 x 5] */
const amb_flywheel_s1_real amb_flywheel_s1_y_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};

/* range of each reference, |r - r0| (the controlled outputs' y_limit) [1 x 5] */
const amb_flywheel_s1_real amb_flywheel_s1_r_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};
