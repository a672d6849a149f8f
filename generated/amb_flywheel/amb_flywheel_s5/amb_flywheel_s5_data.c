/* amb_flywheel_s5_data.c -- constants of controller "amb_flywheel_s5", printed round-trip exact
 * from design.json (digest 2eaf3e17dcf4ea86). Matrices are row-major. Do not edit. */
#include "amb_flywheel_s5_data.h"

#define LIT(x) ((amb_flywheel_s5_real)(x))

/* physical range of each measurement: |y - y0| beyond it is a sensor fault (design.json y_range) [1 x 5] */
const amb_flywheel_s5_real amb_flywheel_s5_y_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};

/* range of each reference, |r - r0| (the controlled outputs' y_limit) [1 x 5] */
const amb_flywheel_s5_real amb_flywheel_s5_r_limit[5] = {
LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045), LIT(0.00045)
};
