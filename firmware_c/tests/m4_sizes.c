/* Compiled to assembly only (make m4-report): the target's sizeof of the public structs. */
#include "auv_core.h"
const unsigned auv_sizeof_config = sizeof(auv_config);
const unsigned auv_sizeof_state = sizeof(auv_state);
const unsigned auv_sizeof_output = sizeof(auv_output);
const unsigned auv_sizeof_measurement = sizeof(auv_measurement);
