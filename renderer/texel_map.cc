#include "renderer/mesh.h"
