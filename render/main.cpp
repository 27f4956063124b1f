#include "render/cli.h"

int main(int argc, char** argv) { return spangle::runCli(argc, argv); }
