object: cržž
