#include "scorer/cascade_stage.h"
