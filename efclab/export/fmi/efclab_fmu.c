/* efclab: the model-independent FMI 2.0 co-simulation wrapper of an exported controller step.
 *
 * Written by hand because it is the interface every FMI importer calls; everything that computes is generated:
 * efclab_model.h (written by `efclab export CONFIG --fmu OUT.fmu`) gives the sizes, the GUID, the variables'
 * value references and the parameters' defaults and bounds, and declares the two CasADi-generated functions
 *
 *   efclab_controller_constants(p) -> q                          once, when initialisation ends
 *   efclab_controller_parametric_step(state, raw, q) -> (next_state, command, demand, allocation)   every step
 *
 * Value references: 0 .. EFCLAB_INPUT_COUNT-1 the raw sensed signals (inputs), then EFCLAB_OUTPUT_COUNT outputs
 * (command, demand, and for EFC the allocation factor), then EFCLAB_PARAMETER_COUNT parameters (fixed: settable
 * until fmi2ExitInitializationMode). fmi2DoStep accepts a communication step of a whole number n >= 1 of
 * controller steps (EFCLAB_SAMPLE_TIME_S); the inputs are held over the n steps; the outputs after the call are
 * those of the last step, computed from the inputs set before it. Anything else is refused with fmi2Error, and
 * the instance stays usable.
 *
 * Build (one shared object per FMU, no prefix):
 *   gcc -O2 -fPIC -shared -I. efclab_fmu.c efclab_model_functions.c -lm -o <modelIdentifier>.so
 * or, for a static link into a real-time target, define FMI2_FUNCTION_PREFIX (see fmi2Functions.h).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "efclab_model.h"

#define EFCLAB_AT_LEAST_ONE(size) ((size) > 0 ? (size) : 1)
#define EFCLAB_OUTPUT_START EFCLAB_INPUT_COUNT
#define EFCLAB_PARAMETER_START (EFCLAB_INPUT_COUNT + EFCLAB_OUTPUT_COUNT)
#define EFCLAB_VARIABLE_COUNT (EFCLAB_PARAMETER_START + EFCLAB_PARAMETER_COUNT)

typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEP_COMPLETE, PHASE_TERMINATED } Phase;

typedef struct {
  fmi2CallbackFunctions callbacks;
  char* instance_name;
  fmi2Boolean logging_on;
  Phase phase;
  fmi2Real time_s;
  fmi2Real inputs[EFCLAB_INPUT_COUNT];
  fmi2Real outputs[EFCLAB_OUTPUT_COUNT];
  fmi2Real parameters[EFCLAB_AT_LEAST_ONE(EFCLAB_PARAMETER_COUNT)];
  fmi2Real state[EFCLAB_AT_LEAST_ONE(EFCLAB_STATE_SIZE)];
  fmi2Real next_state[EFCLAB_AT_LEAST_ONE(EFCLAB_STATE_SIZE)];
  fmi2Real constants[EFCLAB_AT_LEAST_ONE(EFCLAB_CONSTANT_SIZE)];
  /* work arrays of the generated functions: each instance its own, so instances are independent */
  const casadi_real* arguments[EFCLAB_WORK_ARGUMENTS];
  casadi_real* results[EFCLAB_WORK_RESULTS];
  casadi_int integer_work[EFCLAB_WORK_INTEGERS + 1];
  casadi_real real_work[EFCLAB_WORK_REALS + 1];
} Instance;

static void log_message(const Instance* instance, fmi2Status status, const char* category, const char* format, ...) {
  char message[512];
  va_list arguments;
  if (!instance || !instance->callbacks.logger) return;
  if (status == fmi2OK && !instance->logging_on) return;
  va_start(arguments, format);
  vsnprintf(message, sizeof message, format, arguments);
  va_end(arguments);
  instance->callbacks.logger(instance->callbacks.componentEnvironment, instance->instance_name, status, category,
                             "%s", message);
}

static fmi2Status refuse(const Instance* instance, const char* function, const char* reason) {
  log_message(instance, fmi2Error, "logStatusError", "%s: %s", function, reason);
  return fmi2Error;
}

static void reset_instance(Instance* instance) {
  int index;
  instance->phase = PHASE_INSTANTIATED;
  instance->time_s = 0.0;
  for (index = 0; index < EFCLAB_INPUT_COUNT; ++index) instance->inputs[index] = 0.0;
  for (index = 0; index < EFCLAB_OUTPUT_COUNT; ++index) instance->outputs[index] = 0.0;
  for (index = 0; index < EFCLAB_PARAMETER_COUNT; ++index)
    instance->parameters[index] = efclab_parameter_defaults[index];
  /* all zeros: the sensing chain and the fractional filter start in the steady state of the first input */
  for (index = 0; index < EFCLAB_STATE_SIZE; ++index) instance->state[index] = 0.0;
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
  Instance* instance;
  const char* name = instanceName ? instanceName : "";
  (void)fmuResourceLocation;
  (void)visible;
  if (fmuType != fmi2CoSimulation) {
    if (functions && functions->logger)
      functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                        "fmi2Instantiate: this FMU supports co-simulation only");
    return NULL;
  }
  if (!fmuGUID || strcmp(fmuGUID, EFCLAB_MODEL_GUID) != 0) {
    if (functions && functions->logger)
      functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                        "fmi2Instantiate: GUID %s does not match this binary's %s", fmuGUID ? fmuGUID : "(null)",
                        EFCLAB_MODEL_GUID);
    return NULL;
  }
  instance = (Instance*)calloc(1, sizeof(Instance));
  if (!instance) return NULL;
  instance->instance_name = (char*)malloc(strlen(name) + 1);
  if (!instance->instance_name) {
    free(instance);
    return NULL;
  }
  strcpy(instance->instance_name, name);
  if (functions) instance->callbacks = *functions;
  instance->logging_on = loggingOn;
  reset_instance(instance);
  return instance;
}

void fmi2FreeInstance(fmi2Component c) {
  Instance* instance = (Instance*)c;
  if (!instance) return;
  free(instance->instance_name);
  free(instance);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
  Instance* instance = (Instance*)c;
  (void)nCategories;
  (void)categories;
  if (!instance) return fmi2Error;
  instance->logging_on = loggingOn;
  return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  Instance* instance = (Instance*)c;
  (void)toleranceDefined;
  (void)tolerance;
  (void)stopTimeDefined;
  (void)stopTime;
  if (!instance) return fmi2Error;
  if (instance->phase != PHASE_INSTANTIATED)
    return refuse(instance, "fmi2SetupExperiment", "allowed only after fmi2Instantiate or fmi2Reset");
  instance->time_s = startTime;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  Instance* instance = (Instance*)c;
  if (!instance) return fmi2Error;
  if (instance->phase != PHASE_INSTANTIATED)
    return refuse(instance, "fmi2EnterInitializationMode", "allowed only after fmi2Instantiate or fmi2Reset");
  instance->phase = PHASE_INITIALIZATION;
  return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  Instance* instance = (Instance*)c;
  int index;
  if (!instance) return fmi2Error;
  if (instance->phase != PHASE_INITIALIZATION)
    return refuse(instance, "fmi2ExitInitializationMode", "not in initialization mode");
  for (index = 0; index < EFCLAB_PARAMETER_COUNT; ++index) {
    double value = instance->parameters[index];
    if (!(value >= efclab_parameter_minimum[index] && value <= efclab_parameter_maximum[index])) {
      log_message(instance, fmi2Error, "logStatusError", "fmi2ExitInitializationMode: parameter %s = %g outside [%g, %g]",
                  efclab_parameter_names[index], value, efclab_parameter_minimum[index],
                  efclab_parameter_maximum[index]);
      return fmi2Error;
    }
  }
  if (EFCLAB_PARAMETER_COUNT >= 2 &&
      instance->parameters[EFCLAB_PARAMETER_COUNT - 2] > instance->parameters[EFCLAB_PARAMETER_COUNT - 1])
    return refuse(instance, "fmi2ExitInitializationMode", "command_minimum exceeds command_maximum");
  instance->arguments[0] = instance->parameters;
  instance->results[0] = instance->constants;
  if (efclab_controller_constants(instance->arguments, instance->results, instance->integer_work,
                                  instance->real_work, 0))
    return refuse(instance, "fmi2ExitInitializationMode", "the generated constants function failed");
  instance->phase = PHASE_STEP_COMPLETE;
  return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
  Instance* instance = (Instance*)c;
  if (!instance) return fmi2Error;
  if (instance->phase != PHASE_STEP_COMPLETE && instance->phase != PHASE_INITIALIZATION)
    return refuse(instance, "fmi2Terminate", "nothing to terminate");
  instance->phase = PHASE_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  Instance* instance = (Instance*)c;
  if (!instance) return fmi2Error;
  reset_instance(instance);
  return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
  Instance* instance = (Instance*)c;
  size_t index;
  if (!instance) return fmi2Error;
  for (index = 0; index < nvr; ++index) {
    fmi2ValueReference reference = vr[index];
    if (reference < EFCLAB_OUTPUT_START)
      value[index] = instance->inputs[reference];
    else if (reference < EFCLAB_PARAMETER_START)
      value[index] = instance->outputs[reference - EFCLAB_OUTPUT_START];
    else if (reference < EFCLAB_VARIABLE_COUNT)
      value[index] = instance->parameters[reference - EFCLAB_PARAMETER_START];
    else
      return refuse(instance, "fmi2GetReal", "unknown value reference");
  }
  return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
  Instance* instance = (Instance*)c;
  size_t index;
  if (!instance) return fmi2Error;
  if (instance->phase == PHASE_TERMINATED) return refuse(instance, "fmi2SetReal", "the instance is terminated");
  /* check everything first: a refused call changes nothing */
  for (index = 0; index < nvr; ++index) {
    fmi2ValueReference reference = vr[index];
    if (reference >= EFCLAB_VARIABLE_COUNT) return refuse(instance, "fmi2SetReal", "unknown value reference");
    if (reference >= EFCLAB_OUTPUT_START && reference < EFCLAB_PARAMETER_START)
      return refuse(instance, "fmi2SetReal", "outputs cannot be set");
    if (reference >= EFCLAB_PARAMETER_START && instance->phase == PHASE_STEP_COMPLETE)
      return refuse(instance, "fmi2SetReal", "parameters are fixed after fmi2ExitInitializationMode");
    if (!isfinite(value[index])) return refuse(instance, "fmi2SetReal", "value is not finite");
  }
  for (index = 0; index < nvr; ++index) {
    fmi2ValueReference reference = vr[index];
    if (reference < EFCLAB_OUTPUT_START)
      instance->inputs[reference] = value[index];
    else
      instance->parameters[reference - EFCLAB_PARAMETER_START] = value[index];
  }
  return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
  Instance* instance = (Instance*)c;
  double ratio;
  long long steps, step;
  int index;
  (void)noSetFMUStatePriorToCurrentPoint;
  if (!instance) return fmi2Error;
  if (instance->phase != PHASE_STEP_COMPLETE)
    return refuse(instance, "fmi2DoStep", "allowed only after fmi2ExitInitializationMode");
  ratio = communicationStepSize / EFCLAB_SAMPLE_TIME_S;
  steps = llround(ratio);
  if (!(steps >= 1 && fabs(ratio - (double)steps) <= 1e-6)) {
    log_message(instance, fmi2Error, "logStatusError",
                "fmi2DoStep: step %g s is not a whole number of controller steps of %g s", communicationStepSize,
                EFCLAB_SAMPLE_TIME_S);
    return fmi2Error;
  }
  if (fabs(currentCommunicationPoint - instance->time_s) > 1e-6 * EFCLAB_SAMPLE_TIME_S) {
    log_message(instance, fmi2Error, "logStatusError",
                "fmi2DoStep: communication point %.9g s does not follow the last step's end %.9g s",
                currentCommunicationPoint, instance->time_s);
    return fmi2Error;
  }
  for (step = 0; step < steps; ++step) {
    instance->arguments[0] = instance->state;
    instance->arguments[1] = instance->inputs;
    instance->arguments[2] = instance->constants;
    instance->results[0] = instance->next_state;
    for (index = 0; index < 3; ++index) instance->results[1 + index] = NULL;
    for (index = 0; index < EFCLAB_OUTPUT_COUNT; ++index) instance->results[1 + index] = instance->outputs + index;
    if (efclab_controller_parametric_step(instance->arguments, instance->results, instance->integer_work,
                                          instance->real_work, 0))
      return refuse(instance, "fmi2DoStep", "the generated step failed");
    memcpy(instance->state, instance->next_state, sizeof(fmi2Real) * EFCLAB_STATE_SIZE);
  }
  instance->time_s = currentCommunicationPoint + communicationStepSize;
  return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return refuse((Instance*)c, "fmi2CancelStep", "steps are not asynchronous"); }

/* No integer, boolean or string variables. */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
  (void)vr;
  (void)value;
  return nvr ? refuse((Instance*)c, "fmi2GetInteger", "no integer variables") : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
  (void)vr;
  (void)value;
  return nvr ? refuse((Instance*)c, "fmi2GetBoolean", "no boolean variables") : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
  (void)vr;
  (void)value;
  return nvr ? refuse((Instance*)c, "fmi2GetString", "no string variables") : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
  (void)vr;
  (void)value;
  return nvr ? refuse((Instance*)c, "fmi2SetInteger", "no integer variables") : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
  (void)vr;
  (void)value;
  return nvr ? refuse((Instance*)c, "fmi2SetBoolean", "no boolean variables") : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
  (void)vr;
  (void)value;
  return nvr ? refuse((Instance*)c, "fmi2SetString", "no string variables") : fmi2OK;
}

/* canGetAndSetFMUstate, canSerializeFMUstate and providesDirectionalDerivative are false. */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
  (void)FMUstate;
  return refuse((Instance*)c, "fmi2GetFMUstate", "not supported");
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
  (void)FMUstate;
  return refuse((Instance*)c, "fmi2SetFMUstate", "not supported");
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate) {
  (void)FMUstate;
  return refuse((Instance*)c, "fmi2FreeFMUstate", "not supported");
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size) {
  (void)FMUstate;
  (void)size;
  return refuse((Instance*)c, "fmi2SerializedFMUstateSize", "not supported");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
  (void)FMUstate;
  (void)serializedState;
  (void)size;
  return refuse((Instance*)c, "fmi2SerializeFMUstate", "not supported");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate* FMUstate) {
  (void)serializedState;
  (void)size;
  (void)FMUstate;
  return refuse((Instance*)c, "fmi2DeSerializeFMUstate", "not supported");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
  (void)vUnknown_ref;
  (void)nUnknown;
  (void)vKnown_ref;
  (void)nKnown;
  (void)dvKnown;
  (void)dvUnknown;
  return refuse((Instance*)c, "fmi2GetDirectionalDerivative", "not supported");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
  (void)vr;
  (void)order;
  (void)value;
  return nvr ? refuse((Instance*)c, "fmi2SetRealInputDerivatives", "inputs are sampled, not interpolated") : fmi2OK;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
  (void)vr;
  (void)order;
  (void)value;
  return nvr ? refuse((Instance*)c, "fmi2GetRealOutputDerivatives", "not supported") : fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
  (void)s;
  (void)value;
  return refuse((Instance*)c, "fmi2GetStatus", "steps are not asynchronous");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value) {
  Instance* instance = (Instance*)c;
  if (instance && s == fmi2LastSuccessfulTime) {
    *value = instance->time_s;
    return fmi2OK;
  }
  return refuse(instance, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
  (void)s;
  (void)value;
  return refuse((Instance*)c, "fmi2GetIntegerStatus", "not supported");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value) {
  (void)s;
  (void)value;
  return refuse((Instance*)c, "fmi2GetBooleanStatus", "not supported");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
  (void)s;
  (void)value;
  return refuse((Instance*)c, "fmi2GetStringStatus", "not supported");
}
